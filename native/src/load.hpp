// Reading a barrier from disk: a safetensors file (8-byte little-endian header length, a JSON
// header, raw little-endian tensors) and an exported folder checked against its export.json.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "barrier.hpp"

namespace dcbf {

// The barrier in the safetensors bytes; its config from the header's `dcbf.config` unless given.
std::unique_ptr<Barrier> from_safetensors(const std::vector<unsigned char>& bytes, const Json* config);

// The barrier of an exported folder, every file export.json lists checked against its SHA-256.
std::unique_ptr<Barrier> from_export(const std::string& folder);

std::vector<unsigned char> read_file(const std::string& path);

}  // namespace dcbf
