// The readers of load.hpp. Each refusal names the file and what was expected of it.
#include "load.hpp"

#include <cstdint>
#include <cstring>
#include <fstream>
#include <stdexcept>
#include <sys/stat.h>

#include "sha256.hpp"

namespace dcbf {

namespace {

const int EXPORT_VERSION = 2;  // dcbf_zoo.barriers.modeling_onnx.EXPORT_VERSION
const char* WEIGHTS = "weights.safetensors";
const char* MANIFEST = "export.json";
const size_t MAX_BYTES = size_t(64) << 20;

Tensor tensor_at(const std::vector<unsigned char>& bytes, size_t base, const std::string& name, const Json& entry) {
    if (entry.at("dtype").text != "F32") throw std::runtime_error("tensor '" + name + "' is " + entry.at("dtype").text + "; expected F32");
    Tensor t;
    size_t count = 1;
    for (const Json& d : entry.at("shape").items) {
        t.shape.push_back(long(d.number));
        count *= size_t(d.number);
    }
    const Json& offsets = entry.at("data_offsets");
    if (offsets.items.size() != 2) throw std::runtime_error("tensor '" + name + "': data_offsets is not [begin, end]");
    const size_t begin = size_t(offsets.items[0].number), end = size_t(offsets.items[1].number);
    if (end < begin || end - begin != 4 * count || base + end > bytes.size())
        throw std::runtime_error("tensor '" + name + "': its data_offsets do not hold its shape inside the file");
    t.values.resize(count);
    std::memcpy(t.values.data(), bytes.data() + base + begin, 4 * count);  // little-endian float32, as the hosts this builds on
    return t;
}

}  // namespace

std::vector<unsigned char> read_file(const std::string& path) {
    struct stat info;
    if (lstat(path.c_str(), &info) != 0) throw std::runtime_error(path + ": missing; expected the file `dcbf export-onnx --barrier NAME` writes there");
    if (S_ISLNK(info.st_mode)) throw std::runtime_error(path + ": a symbolic link; expected a plain file inside the exported folder");
    if (!S_ISREG(info.st_mode) || size_t(info.st_size) > MAX_BYTES) throw std::runtime_error(path + ": not a plain file of at most 64 MiB");
    std::ifstream in(path, std::ios::binary);
    std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (!in.good() && !in.eof()) throw std::runtime_error(path + ": cannot be read");
    return bytes;
}

std::unique_ptr<Barrier> from_safetensors(const std::vector<unsigned char>& bytes, const Json* config) {
    if (bytes.size() < 8) throw std::runtime_error("safetensors: shorter than its 8-byte header length");
    uint64_t length = 0;
    for (int k = 7; k >= 0; --k) length = (length << 8) | bytes[size_t(k)];
    if (length > bytes.size() - 8) throw std::runtime_error("safetensors: its header length runs past the file's end");
    const Json header = parse_json(std::string(reinterpret_cast<const char*>(bytes.data()) + 8, size_t(length)));
    std::vector<Tensor> tensors;
    std::vector<std::string> names;
    for (const auto& field : header.fields) {
        if (field.first == "__metadata__") continue;
        names.push_back(field.first);
        tensors.push_back(tensor_at(bytes, 8 + size_t(length), field.first, field.second));
    }
    Json own;
    if (config == nullptr) {
        if (!header.has("__metadata__") || !header.at("__metadata__").has("dcbf.config"))
            throw std::runtime_error("safetensors: no dcbf.config in its metadata; expected a zoo card's model.safetensors");
        own = parse_json(header.at("__metadata__").at("dcbf.config").text);
        config = &own;
    }
    return std::unique_ptr<Barrier>(new Barrier(tensors, names, *config));
}

std::unique_ptr<Barrier> from_export(const std::string& folder) {
    const std::string manifest_path = folder + "/" + MANIFEST;
    const std::vector<unsigned char> text = read_file(manifest_path);
    Json manifest;
    try {
        manifest = parse_json(std::string(text.begin(), text.end()));
    } catch (const std::exception& e) {
        throw std::runtime_error(manifest_path + ": " + e.what() + "; expected the file list `dcbf export-onnx` writes");
    }
    if (!manifest.has("format_version") || manifest.at("format_version").number != EXPORT_VERSION)
        throw std::runtime_error(manifest_path + ": format_version is not " + std::to_string(EXPORT_VERSION) + ": export the barrier again");
    const Json& files = manifest.at("files");
    if (!files.has(WEIGHTS))
        throw std::runtime_error(manifest_path + ": lists no " + WEIGHTS + " (an export made before the native runtime): export the barrier again");
    std::vector<unsigned char> weights;
    for (const auto& file : files.fields) {
        const std::string& name = file.first;
        if (name.empty() || name == "." || name == ".." || name == MANIFEST || name.find('/') != std::string::npos)
            throw std::runtime_error(manifest_path + ": lists '" + name + "'; expected names of files inside the folder");
        std::vector<unsigned char> data = read_file(folder + "/" + name);
        const std::string digest = sha256_hex(data.data(), data.size());
        if (!file.second.has("sha256") || digest != file.second.at("sha256").text)
            throw std::runtime_error(folder + "/" + name + ": checksum " + digest + " is not the one export.json lists; expected the file the export wrote (export again)");
        if (name == WEIGHTS) weights = std::move(data);
    }
    if (sha256_hex(weights.data(), weights.size()) != manifest.at("weights_sha256").text)
        throw std::runtime_error(folder + "/" + WEIGHTS + ": not the weights the graphs were made from (export.json's weights_sha256)");
    return from_safetensors(weights, &manifest.at("config"));
}

}  // namespace dcbf
