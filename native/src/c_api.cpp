// The C interface of include/dcbf_native.h: exceptions stop here and become a code and a message.
#include "dcbf_native.h"

#include <cstring>
#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "load.hpp"
#include "sha256.hpp"

struct dcbf_barrier {
    std::unique_ptr<dcbf::Barrier> model;
    std::string error;
};

namespace {

void write_error(char* out, size_t size, const std::string& text) {
    if (out == nullptr || size == 0) return;
    std::strncpy(out, text.c_str(), size - 1);
    out[size - 1] = '\0';
}

template <typename F>
int guarded(dcbf_barrier* b, F&& work) {
    if (b == nullptr) return 2;
    try {
        work();
        b->error.clear();
        return 0;
    } catch (const std::exception& e) {
        b->error = e.what();
        return 1;
    }
}

}  // namespace

extern "C" {

int dcbf_abi_version(void) { return DCBF_ABI_VERSION; }

dcbf_barrier* dcbf_open_export(const char* folder, char* error, size_t error_size) {
    try {
        std::unique_ptr<dcbf_barrier> b(new dcbf_barrier);
        b->model = dcbf::from_export(folder ? folder : "");
        return b.release();
    } catch (const std::exception& e) {
        write_error(error, error_size, e.what());
        return nullptr;
    }
}

dcbf_barrier* dcbf_open_safetensors(const unsigned char* data, size_t size, const char* expected_sha256, char* error, size_t error_size) {
    try {
        if (expected_sha256 != nullptr && dcbf::sha256_hex(data, size) != expected_sha256)
            throw std::runtime_error(std::string("safetensors: checksum is not the expected ") + expected_sha256);
        std::unique_ptr<dcbf_barrier> b(new dcbf_barrier);
        b->model = dcbf::from_safetensors(std::vector<unsigned char>(data, data + size), nullptr);
        return b.release();
    } catch (const std::exception& e) {
        write_error(error, error_size, e.what());
        return nullptr;
    }
}

void dcbf_close(dcbf_barrier* barrier) { delete barrier; }

const char* dcbf_last_error(const dcbf_barrier* barrier) { return barrier ? barrier->error.c_str() : "no barrier"; }

int dcbf_shape(const dcbf_barrier* barrier, int* history, int* hidden, int* encoding_width, int* geometry_columns, int* canonical) {
    if (barrier == nullptr) return 2;
    const dcbf::Barrier& m = *barrier->model;
    *history = m.history;
    *hidden = m.hidden;
    *encoding_width = m.encoding_width;
    *geometry_columns = m.geometry_columns;
    *canonical = m.canonical ? 1 : 0;
    return 0;
}

int dcbf_reserve(dcbf_barrier* barrier, int objects, int candidates) {
    return guarded(barrier, [&] { barrier->model->reserve(objects, candidates); });
}

int dcbf_encode(dcbf_barrier* barrier, const float* history, int m, const float* geometry, int geometry_columns, const float* reference,
                float* encoding) {
    return guarded(barrier, [&] { barrier->model->encode(history, m, geometry, geometry_columns, reference, encoding); });
}

int dcbf_score(dcbf_barrier* barrier, const float* encoding, int m, const float* robot, int c, float* b) {
    return guarded(barrier, [&] { barrier->model->score(encoding, m, robot, c, b); });
}

int dcbf_sha256(const unsigned char* data, size_t size, char* out, size_t out_size) {
    const std::string digest = dcbf::sha256_hex(data, size);
    if (out_size < digest.size() + 1) return 1;
    std::memcpy(out, digest.c_str(), digest.size() + 1);
    return 0;
}

}  // extern "C"
