// SHA-256 (FIPS 180-4), so that the library checks an exported folder's checksums itself.
#pragma once

#include <cstddef>
#include <string>

namespace dcbf {

// "sha256:" and the 64 lower-case hex digits of the digest of `size` bytes at `data`.
std::string sha256_hex(const unsigned char* data, size_t size);

}  // namespace dcbf
