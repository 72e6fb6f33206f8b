// A loop to copy: a recorded episode (the .csv steps file of `dcbf explain --steps`) run through the
// library's filter at 1 kHz, each call timed, and the latency distribution printed.
//
//   replay_1khz EXPORT_FOLDER STEPS.csv [--rate HZ] [--no-pace]
//
// The file's steps (time, robot_x, robot_y, nominal_x, nominal_y, obj<i>_x, _y, _z, _tilt, and
// optionally obj<i>_radius, obj<i>_height, push_height) are what a 25 Hz loop saw. A 1 kHz loop sees
// the same motion more often: at each tick the robot and objects are interpolated between the two
// recorded steps around it, and the nominal move is the recorded one's share of the tick (a move u
// over a period P asked for as u p / P each tick p). The filter keeps its windows at the barrier's
// period from the stamps and judges each tick's move as P of travel at its speed. The loop sleeps to
// the next tick (--no-pace: back to back) and, as a real loop would, allocates nothing per tick.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "dcbf_native.h"

namespace {

struct Recorded {
    std::vector<double> time, robot, nominal, objects, sizes;  // (T,), (T, 2), (T, 2), (T, N, 4), (N, 2)
    int n = 0;
    double push_height = NAN;
    size_t steps() const { return time.size(); }
};

std::vector<std::string> split(const std::string& line) {
    std::vector<std::string> out;
    std::stringstream in(line);
    std::string cell;
    while (std::getline(in, cell, ',')) {
        cell.erase(0, cell.find_first_not_of(" \t"));
        cell.erase(cell.find_last_not_of(" \t\r") + 1);
        out.push_back(cell);
    }
    return out;
}

int column(const std::vector<std::string>& header, const std::string& name) {
    auto at = std::find(header.begin(), header.end(), name);
    return at == header.end() ? -1 : int(at - header.begin());
}

// The steps of a .csv steps file (evaluation/recorded_steps.py); exits naming what is missing.
Recorded read_steps(const char* path) {
    std::ifstream in(path);
    std::string line;
    if (!std::getline(in, line)) { std::fprintf(stderr, "%s: empty; expected a header naming the columns\n", path); std::exit(2); }
    const std::vector<std::string> header = split(line);
    Recorded r;
    while (column(header, "obj" + std::to_string(r.n) + "_x") >= 0) ++r.n;
    const int t = column(header, "time"), push = column(header, "push_height");
    const int rx = column(header, "robot_x"), ry = column(header, "robot_y"), nx = column(header, "nominal_x"), ny = column(header, "nominal_y");
    if (rx < 0 || ry < 0 || nx < 0 || ny < 0) { std::fprintf(stderr, "%s: expected robot_x, robot_y, nominal_x, nominal_y columns\n", path); std::exit(2); }
    const bool sized = column(header, "obj0_radius") >= 0;
    for (size_t k = 0; std::getline(in, line); ++k) {
        const std::vector<std::string> cells = split(line);
        auto value = [&](int c) { return c >= 0 && size_t(c) < cells.size() ? std::strtod(cells[size_t(c)].c_str(), nullptr) : NAN; };
        r.time.push_back(t >= 0 ? value(t) : 0.04 * double(k));
        r.robot.insert(r.robot.end(), {value(rx), value(ry)});
        r.nominal.insert(r.nominal.end(), {value(nx), value(ny)});
        for (int i = 0; i < r.n; ++i)
            for (const char* part : {"_x", "_y", "_z", "_tilt"}) r.objects.push_back(value(column(header, "obj" + std::to_string(i) + part)));
        if (k == 0 && sized) {
            for (int i = 0; i < r.n; ++i)
                r.sizes.insert(r.sizes.end(), {value(column(header, "obj" + std::to_string(i) + "_radius")), value(column(header, "obj" + std::to_string(i) + "_height"))});
            r.push_height = value(push);
        }
    }
    return r;
}

double percentile(std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v.empty() ? NAN : v[std::min(v.size() - 1, size_t(q / 100.0 * double(v.size() - 1) + 0.5))];
}

}  // namespace

int main(int argc, char** argv) {
    if (argc < 3) { std::fprintf(stderr, "usage: %s EXPORT_FOLDER STEPS.csv [--rate HZ] [--no-pace]\n", argv[0]); return 2; }
    double rate = 1000.0;
    bool pace = true;
    for (int k = 3; k < argc; ++k) {
        if (std::string(argv[k]) == "--rate" && k + 1 < argc) rate = std::atof(argv[++k]);
        else if (std::string(argv[k]) == "--no-pace") pace = false;
    }
    char error[512];
    dcbf_filter* filter = dcbf_filter_open(argv[1], error, sizeof error);
    if (filter == nullptr) { std::fprintf(stderr, "%s\n", error); return 1; }
    const Recorded r = read_steps(argv[2]);
    if (r.steps() < 2) { std::fprintf(stderr, "%s: fewer than two steps\n", argv[2]); return 2; }
    const int n = r.n;
    dcbf_filter_reserve(filter, n);
    std::vector<double> objects(size_t(4 * n)), latency;
    const double tick = 1.0 / rate, start = r.time.front(), end = r.time.back();
    latency.reserve(size_t((end - start) / tick) + 2);
    int refused = 0, fallbacks = 0, untrusted = 0, late = 0;
    auto next = std::chrono::steady_clock::now();
    for (double now = start; now <= end + 1e-9; now += tick) {
        size_t k = 0;  // the recorded step at or before now
        while (k + 2 < r.steps() && r.time[k + 1] <= now + 1e-12) ++k;
        const double span = r.time[k + 1] - r.time[k], w = std::min(1.0, std::max(0.0, (now - r.time[k]) / span));
        double robot[2], u_nom[2], u_safe[2];
        for (int q = 0; q < 2; ++q) {
            robot[q] = (1 - w) * r.robot[2 * k + size_t(q)] + w * r.robot[2 * (k + 1) + size_t(q)];
            u_nom[q] = r.nominal[2 * k + size_t(q)] * tick / span;
        }
        for (size_t q = 0; q < objects.size(); ++q) objects[q] = (1 - w) * r.objects[k * objects.size() + q] + w * r.objects[(k + 1) * objects.size() + q];
        dcbf_info info;
        const auto before = std::chrono::steady_clock::now();
        dcbf_filter_step(filter, now, robot, objects.data(), n, u_nom, r.sizes.empty() ? nullptr : r.sizes.data(), r.push_height, u_safe, &info);
        const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - before).count();
        latency.push_back(seconds);
        late += seconds > tick;
        refused += !info.nominal_kept && !info.untrusted;
        fallbacks += info.fallback;
        untrusted += info.untrusted;
        next += std::chrono::nanoseconds(long(tick * 1e9));
        if (pace) std::this_thread::sleep_until(next);
    }
    std::printf("%zu calls at %.0f Hz over %.2f s of %d objects: %d refused, %d fell back, %d untrusted\n", latency.size(), rate, end - start, n,
                refused, fallbacks, untrusted);
    std::printf("latency (ms): median %.4f  p90 %.4f  p99 %.4f  max %.4f; %d calls (%.2f%%) over the %.3f ms period\n", 1e3 * percentile(latency, 50),
                1e3 * percentile(latency, 90), 1e3 * percentile(latency, 99), 1e3 * percentile(latency, 100), late, 100.0 * late / double(latency.size()),
                1e3 * tick);
    dcbf_filter_close(filter);
    return 0;
}
