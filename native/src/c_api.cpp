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
#include "step.hpp"

struct dcbf_barrier {
    std::unique_ptr<dcbf::Barrier> model;
    std::string error;
};

struct dcbf_filter {
    std::unique_ptr<dcbf::Barrier> owned;  // dcbf_filter_open's own barrier; none for dcbf_filter_new
    std::unique_ptr<dcbf::Filter> filter;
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

dcbf_filter* dcbf_filter_open(const char* folder, char* error, size_t error_size) {
    try {
        std::unique_ptr<dcbf_filter> f(new dcbf_filter);
        const std::string path = std::string(folder ? folder : "") + "/export.json";
        f->owned = dcbf::from_export(folder ? folder : "");  // every checksum checked first
        const std::vector<unsigned char> text = dcbf::read_file(path);
        dcbf::Json manifest = dcbf::parse_json(std::string(text.begin(), text.end()));
        if (!manifest.has("reach")) throw std::runtime_error(path + ": no reach (an export made before the native step): export the barrier again");
        manifest.fields["filter"] = manifest.at("filter_defaults");
        f->filter.reset(new dcbf::Filter(*f->owned, dcbf::settings_from(manifest)));
        return f.release();
    } catch (const std::exception& e) {
        write_error(error, error_size, e.what());
        return nullptr;
    }
}

dcbf_filter* dcbf_filter_new(dcbf_barrier* barrier, const char* settings_json, char* error, size_t error_size) {
    try {
        if (barrier == nullptr || settings_json == nullptr) throw std::runtime_error("dcbf_filter_new: expected a barrier and its settings as JSON");
        std::unique_ptr<dcbf_filter> f(new dcbf_filter);
        f->filter.reset(new dcbf::Filter(*barrier->model, dcbf::settings_from(dcbf::parse_json(settings_json))));
        return f.release();
    } catch (const std::exception& e) {
        write_error(error, error_size, e.what());
        return nullptr;
    }
}

void dcbf_filter_close(dcbf_filter* filter) { delete filter; }

const char* dcbf_filter_last_error(const dcbf_filter* filter) { return filter ? filter->error.c_str() : "no filter"; }

int dcbf_filter_reset(dcbf_filter* filter) {
    if (filter == nullptr) return 2;
    filter->filter->reset();
    return 0;
}

int dcbf_filter_reserve(dcbf_filter* filter, int objects) {
    if (filter == nullptr) return 2;
    try {
        filter->filter->reserve(objects);
        return 0;
    } catch (const std::exception& e) {
        filter->error = e.what();
        return 1;
    }
}

int dcbf_filter_step(dcbf_filter* filter, double time, const double* robot, const double* objects, int n, const double* u_nom,
                     const double* sizes, double push_height, double* u_safe, dcbf_info* info) {
    if (filter == nullptr || u_safe == nullptr || info == nullptr) return 2;
    try {
        filter->filter->step(time, robot, objects, n, u_nom, sizes, push_height, u_safe, info);
        return 0;
    } catch (const std::exception& e) {  // never expected: the step refuses bad input itself
        filter->error = e.what();
        u_safe[0] = u_safe[1] = 0.0;
        return 1;
    }
}

int dcbf_sha256(const unsigned char* data, size_t size, char* out, size_t out_size) {
    const std::string digest = dcbf::sha256_hex(data, size);
    if (out_size < digest.size() + 1) return 1;
    std::memcpy(out, digest.c_str(), digest.size() + 1);
    return 0;
}

}  // extern "C"
