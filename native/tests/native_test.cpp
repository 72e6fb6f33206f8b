// The library's own test, run by ctest (and by the Python suite through ctest): SHA-256 on the
// standard's test vectors; with an exported folder, that it opens, refuses a wrong checksum, and
// allocates nothing on a call the size of one before; with a probe file, that its B are torch's.
//   dcbf_native_test [EXPORT_FOLDER [PROBE_FILE]]   (or the environment's DCBF_TEST_EXPORT, DCBF_TEST_PROBE)
// A probe file: int32 M, T, G, C, then float32 history (M, T, 4), geometry (M, G), reference (M, 2),
// robot (M, C, 2) and torch's B (M, C).
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <new>
#include <string>
#include <vector>

#include "dcbf_native.h"

static long allocations = 0;
void* operator new(std::size_t size) {
    ++allocations;
    if (void* p = std::malloc(size ? size : 1)) return p;
    throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }

static int failures = 0;
#define CHECK(cond, ...)                                              \
    do {                                                              \
        if (!(cond)) {                                                \
            ++failures;                                               \
            std::fprintf(stderr, "FAILED %s:%d: ", __FILE__, __LINE__); \
            std::fprintf(stderr, __VA_ARGS__);                        \
            std::fprintf(stderr, "\n");                               \
        }                                                             \
    } while (0)

static void test_sha256() {
    struct Case { std::string text, digest; } cases[] = {
        {"", "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855"},
        {"abc", "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"},
        {"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq", "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1"},
        {std::string(1000000, 'a'), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0"},
    };
    for (const Case& c : cases) {
        char out[80];
        dcbf_sha256(reinterpret_cast<const unsigned char*>(c.text.data()), c.text.size(), out, sizeof out);
        CHECK(std::string(out) == "sha256:" + c.digest, "sha256 of %zu bytes: %s", c.text.size(), out);
    }
}

static std::vector<float> take(std::ifstream& in, size_t n) {
    std::vector<float> v(n);
    in.read(reinterpret_cast<char*>(v.data()), std::streamsize(4 * n));
    return v;
}

static void test_probe(dcbf_barrier* b, const char* path) {
    std::ifstream in(path, std::ios::binary);
    int32_t dims[4];
    in.read(reinterpret_cast<char*>(dims), sizeof dims);
    const int m = dims[0], t = dims[1], g = dims[2], c = dims[3];
    std::vector<float> hist = take(in, size_t(m) * t * 4), geometry = take(in, size_t(m) * g), reference = take(in, size_t(m) * 2);
    std::vector<float> robot = take(in, size_t(m) * c * 2), expected = take(in, size_t(m) * c);
    CHECK(in.good(), "probe %s: shorter than its sizes say", path);
    int history, hidden, width, columns, canonical;
    dcbf_shape(b, &history, &hidden, &width, &columns, &canonical);
    std::vector<float> encoding(size_t(m) * width), got(size_t(m) * c);
    const int rc = dcbf_encode(b, hist.data(), m, g ? geometry.data() : nullptr, g, canonical ? reference.data() : nullptr, encoding.data());
    CHECK(rc == 0 && dcbf_score(b, encoding.data(), m, robot.data(), c, got.data()) == 0, "encode/score: %s", dcbf_last_error(b));
    double worst = 0;
    for (size_t k = 0; k < got.size(); ++k) worst = std::fmax(worst, std::fabs(double(got[k]) - expected[k]));
    std::printf("probe: %d histories x %d moves, max |B - torch's B| = %.3g\n", m, c, worst);
    CHECK(worst <= 1e-5, "B differs from torch's by %.3g (tolerance 1e-5)", worst);
    const long before = allocations;  // the same sizes again: nothing may be allocated
    dcbf_encode(b, hist.data(), m, g ? geometry.data() : nullptr, g, canonical ? reference.data() : nullptr, encoding.data());
    dcbf_score(b, encoding.data(), m, robot.data(), c, got.data());
    CHECK(allocations == before, "a repeated call allocated %ld times; expected none", allocations - before);
}

// The filter's step on a made-up scene: a bottle pushed ahead of the robot, others at rest, one
// missing for a while; after the first steps no step allocates, and the moves stay finite.
static void test_step(const char* folder) {
    char error[512] = {0};
    dcbf_filter* f = dcbf_filter_open(folder, error, sizeof error);
    CHECK(f != nullptr, "cannot open the filter on %s: %s", folder, error);
    if (f == nullptr) return;
    const int n = 40;
    std::vector<double> objects(4 * n), sizes(2 * n);
    for (int i = 0; i < n; ++i) {
        objects[4 * i] = 0.06 * (i % 8) - 0.2;
        objects[4 * i + 1] = 0.06 * (i / 8) - 0.1;
        objects[4 * i + 2] = 0.1;
        sizes[2 * i] = 0.03;
        sizes[2 * i + 1] = 0.2;
    }
    dcbf_filter_reserve(f, n);
    double robot[2] = {-0.3, 0.0}, u_nom[2] = {0.01, 0.0}, u[2];
    dcbf_info info;
    long before = 0, refused = 0;
    for (int k = 0; k < 300; ++k) {
        if (k == 100) before = allocations;
        objects[4 * 3] += 0.001;  // one bottle sliding
        const bool hidden = k % 50 > 40;
        if (hidden) objects[4 * 5] = objects[4 * 5 + 1] = objects[4 * 5 + 2] = objects[4 * 5 + 3] = NAN;
        dcbf_filter_step(f, 0.01 * k, robot, objects.data(), n, u_nom, sizes.data(), 0.1, u, &info);
        if (hidden) { objects[4 * 5] = 0.1; objects[4 * 5 + 1] = -0.04; objects[4 * 5 + 2] = 0.1; objects[4 * 5 + 3] = 0.0; }
        CHECK(!info.untrusted && std::isfinite(u[0]) && std::isfinite(u[1]), "step %d: %s", k, info.reason);
        refused += !info.nominal_kept;
        robot[0] += u[0];
        robot[1] += u[1];
    }
    std::printf("step: 300 calls at 100 Hz on %d objects, %ld refused; %ld allocations after the 100th\n", n, refused, allocations - before);
    CHECK(allocations == before, "the step allocated %ld times after its first 100 calls; expected none", allocations - before);
    CHECK(refused > 0, "no move was refused: the scene does not exercise the grid");
    dcbf_filter_close(f);
}

static void test_export(const char* folder, const char* probe) {
    char error[512] = {0};
    dcbf_barrier* b = dcbf_open_export(folder, error, sizeof error);
    CHECK(b != nullptr, "cannot open %s: %s", folder, error);
    if (b == nullptr) return;
    std::ifstream in(std::string(folder) + "/weights.safetensors", std::ios::binary);
    std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const char* wrong = "sha256:0000000000000000000000000000000000000000000000000000000000000001";
    CHECK(dcbf_open_safetensors(bytes.data(), bytes.size(), wrong, error, sizeof error) == nullptr, "a wrong checksum was not refused");
    CHECK(std::strstr(error, "checksum") != nullptr, "the refusal does not name the checksum: %s", error);
    if (probe != nullptr) test_probe(b, probe);
    dcbf_close(b);
    test_step(folder);
}

int main(int argc, char** argv) {
    test_sha256();
    const char* folder = argc > 1 ? argv[1] : std::getenv("DCBF_TEST_EXPORT");
    const char* probe = argc > 2 ? argv[2] : std::getenv("DCBF_TEST_PROBE");
    if (folder != nullptr && folder[0]) test_export(folder, probe != nullptr && probe[0] ? probe : nullptr);
    std::printf("%s: %d failure(s)\n", folder != nullptr && folder[0] ? folder : "checksums only", failures);
    return failures ? 1 : 0;
}
