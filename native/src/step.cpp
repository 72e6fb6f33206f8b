// The filter's step of step.hpp, rule by rule as dcbf_zoo/runtime (filter.py, observed.py, history.py,
// tracks.py, candidates.py, reach.py) takes it; the names of those modules' functions are given where
// a block follows one.
#include "step.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace dcbf {

namespace {

const double MATCH = 1e-6;       // history.MATCH, tracks.MATCH
const double NEAR = 1e-9;        // candidates.NEAR
const double SLACK = 1e-12;      // candidates.APPROACH_SLACK
const double BOUND = 1e4;        // inputs.BOUND
const double TIME_BOUND = 1e10;  // inputs.TIME_BOUND
const int BATCHES[3] = {9, 16, 32};
const double INF = std::numeric_limits<double>::infinity();
const double PI = 3.14159265358979323846;

bool is_close(double a, double b) { return std::fabs(a - b) <= std::max(1e-6 * std::max(std::fabs(a), std::fabs(b)), 1e-9); }

double number(const Json& v, const char* key, double fallback) {
    return v.has(key) && v.at(key).is_number() ? v.at(key).number : fallback;
}

}  // namespace

Settings settings_from(const Json& values) {
    Settings s;
    const Json& f = values.at("filter");
    s.radius = number(f, "radius", s.radius);
    s.motion_tolerance = number(f, "motion_tolerance", s.motion_tolerance);
    s.tilt_tolerance_deg = number(f, "tilt_tolerance_deg", s.tilt_tolerance_deg);
    s.max_step = number(f, "max_step", s.max_step);
    s.margin = number(f, "margin", s.margin);
    s.lead = number(f, "lead", s.lead);
    s.candidates = int(number(f, "candidates", s.candidates));
    s.lengths = int(number(f, "lengths", s.lengths));
    s.control_period = number(f, "control_period", 0.0);
    s.hold_missing = number(f, "hold_missing", s.hold_missing);
    // a card that names no choice rules was published under the paper's (settings.CARD_RULES)
    s.ties_barrier = f.has("ties") && f.at("ties").text == "barrier";
    s.fallback_no_retreat = f.has("fallback") && f.at("fallback").text == "no-retreat";
    if (values.has("envelope")) s.period = number(values.at("envelope"), "control_period", s.period);
    const Json& reach = values.at("reach");
    s.reach = number(reach, "distance", s.reach);
    s.ee_radius = number(reach, "ee_radius", s.ee_radius);
    s.object_radius = number(reach, "object_radius", s.object_radius);
    if (s.candidates < s.lengths || s.lengths < 1 || s.candidates % s.lengths) throw std::runtime_error("filter candidates: expected a multiple of lengths");
    if (!(s.max_step > 0) || !(s.period > 0) || s.margin < 0) throw std::runtime_error("filter settings: max_step and the period must be positive, the margin >= 0");
    return s;
}

Filter::Filter(Barrier& barrier, const Settings& settings) : barrier_(barrier), s_(settings), t_(barrier.history) {
    if (barrier.geometry_columns > 3) throw std::runtime_error("this barrier reads 6 geometry columns (mass, extent, com): the native step passes 3");
    reset();
}

void Filter::reset() {
    count_ = 0;
    head_ = 0;
    n_ = -1;
    steps_ = 0;
    measured_ = s_.period;
    last_.clear();
    seen_at_.clear();
    seen_.clear();
    unknown_.clear();
    complete_ = true;
    track_time_set_ = false;
    have_geometry_ = false;
    fell_back_ = false;
    forget();
}

void Filter::reserve(int objects) {
    const int c = 2 + s_.candidates;
    const size_t n = size_t(objects);
    window_.reserve(size_t(t_) * n * 4);
    last_.reserve(n * 4); seen_at_.reserve(n); seen_.reserve(n); unknown_.reserve(n);
    geometry_.reserve(n * 3);
    which_.reserve(n); lost_.reserve(n); order_.reserve(size_t(c)); scored_.reserve(size_t(c));
    cand_.reserve(size_t(c) * 2); dist_.reserve(size_t(c)); b_.reserve(size_t(c)); done_.reserve(size_t(c));
    scores_.reserve(n * size_t(c)); origin_.reserve(n * 2);
    hist_.reserve(n * size_t(t_) * 4); ref_.reserve(n * 2); enc_.reserve(n * size_t(barrier_.encoding_width));
    robots_.reserve(n * size_t(c) * 2); part_.reserve(n * size_t(c));
    kept_.reserve(n * 4); mask_.reserve(size_t(c)); robots_moves_.reserve(size_t(c) * 2); batch_scores_.reserve(n * size_t(c));
    part_geometry_.reserve(n * 3); hit_.reserve(n); still_.reserve(n); miss_.reserve(n);
    miss_hist_.reserve(n * size_t(t_) * 4); miss_geometry_.reserve(n * 3); miss_ref_.reserve(n * 2);
    miss_enc_.reserve(n * size_t(barrier_.encoding_width));
    kept_valid_.reserve(n); kept_h_.reserve(n * size_t(barrier_.hidden)); kept_key_.reserve(n * size_t(t_) * 2); kept_geometry_.reserve(n * 3);
    stamps_.reserve(size_t(std::max(cap_, std::max(2 * t_, 16)))); states_.reserve(size_t(std::max(cap_, std::max(2 * t_, 16))) * n * 4);
    barrier_.reserve(objects, c);
}

// -- inputs (runtime/inputs.py): why a step's input cannot be trusted, or true ---------------------

namespace {

bool finite_within(const double* v, int count, double bound) {
    for (int k = 0; k < count; ++k)
        if (!std::isfinite(v[k]) || std::fabs(v[k]) > bound) return false;
    return true;
}

// Each row all finite (within BOUND) or all NaN (not seen).
bool objects_readable(const double* objects, int n, std::string& why) {
    for (int i = 0; i < n; ++i) {
        const double* row = objects + 4 * i;
        const bool gone = std::isnan(row[0]) && std::isnan(row[1]) && std::isnan(row[2]) && std::isnan(row[3]);
        if (!gone && !finite_within(row, 4, BOUND)) {
            why = "objects row " + std::to_string(i) + " is partly missing or not finite; expected (x, y, z, tilt) finite, or a row of NaN for an object not seen";
            return false;
        }
    }
    return true;
}

}  // namespace

bool Filter::read(double time, const double* robot, const double* objects, int n, const double* u, const double* sizes, double push_height,
                  std::string& why) {
    if (n < 0 || (n > 0 && objects == nullptr)) { why = "objects: expected (N, 4) states, N >= 0"; return false; }
    if (robot == nullptr || !finite_within(robot, 2, BOUND)) { why = "robot_xy: expected 2 finite numbers (m)"; return false; }
    if (!objects_readable(objects, n, why)) return false;
    if (u == nullptr || !finite_within(u, 2, BOUND)) { why = "u_nom: expected 2 finite numbers (m)"; return false; }
    if (!std::isnan(time) && !(std::isfinite(time) && std::fabs(time) <= TIME_BOUND)) { why = "time: expected a real number of seconds"; return false; }
    if (!std::isnan(push_height) && !(std::isfinite(push_height) && std::fabs(push_height) <= BOUND)) { why = "push_height: expected a real number of metres"; return false; }
    if (sizes != nullptr)
        for (int k = 0; k < 2 * n; ++k)
            if (!(std::isfinite(sizes[k]) && sizes[k] >= 0 && sizes[k] <= BOUND)) { why = "sizes must be finite, non-negative metres; expected (N, 2): radius, height per object"; return false; }
    if (barrier_.geometry_columns && n > 0 && (sizes == nullptr || std::isnan(push_height))) {
        why = "this barrier reads each object's geometry: pass sizes (N, 2) and push_height";
        return false;
    }
    return true;
}

// -- tracks (runtime/tracks.py ObjectTracks.update): the states kept for seen, held and never-seen objects

void Filter::track(double now, const double* objects, int n, std::vector<double>& kept) {
    if (last_.size() != size_t(4 * n) || (track_time_set_ && now < track_time_) || n_track_ != n) {
        last_.assign(size_t(4 * n), std::nan(""));
        seen_at_.assign(size_t(n), -INF);
        seen_.assign(size_t(n), 1);
        unknown_.assign(size_t(n), 0);
        n_track_ = n;
    }
    track_time_ = now;
    track_time_set_ = true;
    bool all_seen = true;
    for (int i = 0; i < n; ++i) all_seen = all_seen && !std::isnan(objects[4 * i]);
    kept.assign(objects, objects + 4 * n);
    if (all_seen) {
        if (!complete_) { std::fill(seen_.begin(), seen_.end(), 1); std::fill(unknown_.begin(), unknown_.end(), 0); }
        complete_ = true;
        std::copy(objects, objects + 4 * n, last_.begin());
        std::fill(seen_at_.begin(), seen_at_.end(), now);
        return;
    }
    complete_ = true;
    for (int i = 0; i < n; ++i) {
        const double* row = objects + 4 * i;
        seen_[size_t(i)] = !(std::isnan(row[0]) && std::isnan(row[1]) && std::isnan(row[2]) && std::isnan(row[3]));
        if (seen_[size_t(i)]) {
            std::copy(row, row + 4, last_.begin() + 4 * i);
            seen_at_[size_t(i)] = now;
        }
        unknown_[size_t(i)] = !seen_[size_t(i)] && std::isfinite(seen_at_[size_t(i)]) && (now - seen_at_[size_t(i)] > s_.hold_missing + MATCH);
        complete_ = complete_ && seen_[size_t(i)];
    }
    if (!complete_) std::copy(last_.begin(), last_.end(), kept.begin());
}

// -- histories (runtime/history.py ObjectHistory): stamped states in a ring, read back at P ----------

namespace {

// The ring's k-th held stamp (0: the oldest).
inline size_t slot(int head, int k, int cap) { return size_t((head + k) % cap); }

}  // namespace

// Add `objects` (n_ of them, kept states) at `now`; true when the histories started over.
bool Filter::push_states(double now, const double* objects, int n) {
    const bool held = count_ > 0;
    const double last = held ? stamps_[slot(head_, count_ - 1, cap_)] : 0.0;
    const bool same_shape = held && n == n_;
    if (same_shape && std::fabs(now - last) <= MATCH) {  // called again at the same moment: replace the newest
        std::copy(objects, objects + 4 * n, states_.begin() + long(slot(head_, count_ - 1, cap_) * size_t(4 * n)));
        return false;
    }
    const bool restarted = !same_shape || now < last;
    if (restarted) {
        n_ = n;
        head_ = 0;
        count_ = 0;
        if (cap_ < std::max(2 * t_, 16) || states_.size() < size_t(cap_) * size_t(4 * n)) {
            cap_ = std::max(cap_, std::max(2 * t_, 16));
            stamps_.assign(size_t(cap_), 0.0);
            states_.assign(size_t(cap_) * size_t(4 * n), 0.0);
        }
    }
    if (count_ == cap_) grow();
    const size_t at = slot(head_, count_, cap_);
    stamps_[at] = now;
    std::copy(objects, objects + 4 * n, states_.begin() + long(at * size_t(4 * n)));
    ++count_;
    // forget stamps before the last one at or before the window's oldest target (it brackets it)
    const double oldest = now - (t_ - 1) * s_.period - MATCH;
    int keep = 0;
    while (keep < count_ && stamps_[slot(head_, keep, cap_)] <= oldest) ++keep;
    keep -= 1;
    if (keep > 0) {
        const int drop = std::min(keep, count_ - 1);
        head_ = int(slot(head_, drop, cap_));
        count_ -= drop;
    }
    return restarted;
}

// A full ring twice the size, the held stamps moved to its front (a loop faster than it has seen).
void Filter::grow() {
    const int cap = 2 * cap_;
    const size_t row = size_t(4 * n_);
    std::vector<double> stamps(static_cast<size_t>(cap)), states(static_cast<size_t>(cap) * row);
    for (int k = 0; k < count_; ++k) {
        stamps[size_t(k)] = stamps_[slot(head_, k, cap_)];
        std::copy(states_.begin() + long(slot(head_, k, cap_) * row), states_.begin() + long((slot(head_, k, cap_) + 1) * row),
                  states.begin() + long(size_t(k) * row));
    }
    stamps_.swap(stamps);
    states_.swap(states);
    cap_ = cap;
    head_ = 0;
}

// The (T, N, 4) window at now, now - P, ...: a stamp's own states within MATCH, the first before the
// first stamp, else the two stamps' linear interpolation (ObjectHistory._at); then backfilled.
void Filter::build_window() {
    const int n = n_;
    const size_t row = size_t(4 * n);
    window_.resize(size_t(t_) * row);
    const double newest = stamps_[slot(head_, count_ - 1, cap_)];
    const int last = count_ - 1;
    for (int k = 0; k < t_; ++k) {
        const double target = newest - s_.period * double(t_ - 1 - k);
        int after = 0;  // the first stamp >= target - MATCH
        while (after <= last && stamps_[slot(head_, after, cap_)] < target - MATCH) ++after;
        const int a = std::min(after, last), b = std::max(after - 1, 0);
        const double ta = stamps_[slot(head_, a, cap_)], tb = stamps_[slot(head_, b, cap_)];
        const bool exact_after = after > last || after == 0 || std::fabs(ta - target) <= MATCH;
        const bool exact_before = !exact_after && std::fabs(tb - target) <= MATCH;
        const double* sa = states_.data() + slot(head_, a, cap_) * row;
        const double* sb = states_.data() + slot(head_, b, cap_) * row;
        double* out = window_.data() + size_t(k) * row;
        if (exact_after || exact_before) {
            std::copy(exact_before ? sb : sa, (exact_before ? sb : sa) + row, out);
            continue;
        }
        const double w = (target - tb) / (ta - tb);
        for (size_t q = 0; q < row; ++q) out[q] = (1 - w) * sb[q] + w * sa[q];
    }
    for (int j = 0; j < n; ++j) {  // tracks.backfill: an object first seen within the window stood there before
        int first = 0;
        while (first < t_ && std::isnan(window_[size_t(first) * row + size_t(4 * j)])) ++first;
        if (first == 0 || first == t_) continue;
        for (int k = 0; k < first; ++k)
            std::copy(window_.begin() + long(size_t(first) * row + size_t(4 * j)), window_.begin() + long(size_t(first) * row + size_t(4 * j + 4)),
                      window_.begin() + long(size_t(k) * row + size_t(4 * j)));
    }
}

// ObservedObjects.push: tracks, histories, the window; whether they started over, and the period.
bool Filter::push(double now, const double* objects, int n, double& period) {
    const bool had = count_ > 0;
    const double previous = had ? stamps_[slot(head_, count_ - 1, cap_)] : 0.0;
    if (!had) {  // the histories start over, and so does what the filter knows of each object
        last_.clear();
        track_time_set_ = false;
        complete_ = true;
    }
    track(now, objects, n, kept_);
    const bool restarted = push_states(now, kept_.data(), n);
    if (restarted) forget();  // histories that start over forget their kept encodings too
    build_window();
    ++steps_;
    if (s_.control_period > 0) period = s_.control_period;
    else {
        if (!had || now < previous - MATCH) measured_ = s_.period;
        else if (now - previous > MATCH) measured_ = now - previous;
        period = measured_;
    }
    return restarted;
}

// -- the objects asked about (ObservedObjects.evaluated, reach.Reach.within) --------------------------

void Filter::evaluated(const double* robot) {
    const int n = n_;
    const size_t row = size_t(4 * n);
    const double* now = window_.data() + size_t(t_ - 1) * row;
    const double tilt_limit = s_.tilt_tolerance_deg * PI / 180.0;
    which_.clear();
    lost_.clear();
    n_beyond_ = 0;
    for (int pass = 0; pass < 2; ++pass) {  // the known objects asked about, then the unknown ones near the robot
        for (int j = 0; j < n; ++j) {
            const double distance = std::hypot(now[4 * j] - robot[0], now[4 * j + 1] - robot[1]);
            const bool near = distance <= s_.radius;
            const bool unknown = !complete_ && unknown_[size_t(j)];
            if (pass == 1) {
                if (near && unknown) lost_.push_back(j);
                continue;
            }
            const double radius = have_geometry_ ? double(geometry_[size_t(3 * j)]) : s_.object_radius;
            const bool within = s_.reach_known ? (have_geometry_ ? distance - radius <= s_.reach + s_.ee_radius
                                                                 : distance <= s_.reach + s_.ee_radius + s_.object_radius)
                                               : true;
            const bool inside = within || near;
            if (!inside && std::isfinite(distance)) ++n_beyond_;
            bool moved = false;
            if (inside) {
                const double* first = window_.data() + size_t(4 * j);
                for (int k = 1; k < t_ && !moved; ++k) {
                    const double* s = window_.data() + size_t(k) * row + size_t(4 * j);
                    moved = std::hypot(s[0] - first[0], s[1] - first[1]) > s_.motion_tolerance || std::fabs(s[3] - first[3]) > tilt_limit;
                }
            }
            const bool known = complete_ || (std::isfinite(seen_at_[size_t(j)]) && !unknown_[size_t(j)]);
            if ((near || moved) && known) which_.push_back(j);
        }
    }
    n_known_ = int(which_.size());
    which_.insert(which_.end(), lost_.begin(), lost_.end());
}

// -- the barrier's questions (barriers/scoring.py StepScorer.begin and score) -----------------------

void Filter::begin() {
    const int m = n_known_;
    const size_t row = size_t(4 * n_);
    hist_.resize(size_t(m) * size_t(t_) * 4);
    origin_.resize(size_t(m) * 2);
    ref_.resize(size_t(m) * 2);
    enc_.resize(size_t(m) * size_t(barrier_.encoding_width));
    part_geometry_.resize(size_t(m) * 3);
    for (int i = 0; i < m; ++i) {
        const int j = which_[size_t(i)];
        const double x0 = window_[size_t(4 * j)], y0 = window_[size_t(4 * j + 1)];  // inference.object_frames
        origin_[size_t(2 * i)] = x0;
        origin_[size_t(2 * i + 1)] = y0;
        for (int k = 0; k < t_; ++k) {
            const double* s = window_.data() + size_t(k) * row + size_t(4 * j);
            float* h = hist_.data() + (size_t(i) * t_ + size_t(k)) * 4;
            h[0] = float(s[0] - x0);
            h[1] = float(s[1] - y0);
            h[2] = float(s[2]);
            h[3] = float(s[3]);
        }
        ref_[size_t(2 * i)] = float(robot_[0] - x0);
        ref_[size_t(2 * i + 1)] = float(robot_[1] - y0);
        if (have_geometry_) std::copy(geometry_.begin() + 3 * j, geometry_.begin() + 3 * j + 3, part_geometry_.begin() + 3 * i);
    }
    if (m) encode_known();
}

// The step's encodings: those of objects at rest kept from an earlier step where their height, tilt
// and geometry are unchanged (to STILL), the frame computed again; the rest encoded (StepScorer.begin).
void Filter::encode_known() {
    const int m = n_known_, t = t_, h = barrier_.hidden, e = barrier_.encoding_width;
    const float still_limit = 1e-6f;  // scoring.STILL
    const float* geometry = have_geometry_ ? part_geometry_.data() : nullptr;
    // Python keeps them from 32 objects (scoring.KEEP_FROM: below it its lookup costs more than it saves);
    // here the lookup costs less than one object's encoding, so they are kept from one
    if (barrier_.lstm_layers() != 1) {
        barrier_.encode(hist_.data(), m, geometry, 3, ref_.data(), enc_.data());
        return;
    }
    if (kept_valid_.size() < size_t(n_)) {
        kept_valid_.resize(size_t(n_), 0);
        kept_h_.resize(size_t(n_) * h);
        kept_key_.resize(size_t(n_) * t * 2);
        kept_geometry_.resize(size_t(n_) * 3);
    }
    hit_.assign(size_t(m), 0);
    still_.assign(size_t(m), 0);
    miss_.clear();
    for (int i = 0; i < m; ++i) {
        const float* hi = hist_.data() + size_t(i) * t * 4;
        bool still = true;
        for (int k = 0; k < t && still; ++k) still = std::fabs(hi[4 * k]) <= still_limit && std::fabs(hi[4 * k + 1]) <= still_limit;
        const int j = which_[size_t(i)];
        bool hit = still && kept_valid_[size_t(j)];
        for (int k = 0; k < t && hit; ++k)
            hit = std::fabs(kept_key_[(size_t(j) * t + k) * 2] - hi[4 * k + 2]) <= still_limit && std::fabs(kept_key_[(size_t(j) * t + k) * 2 + 1] - hi[4 * k + 3]) <= still_limit;
        for (int q = 0; q < 3 && hit && geometry; ++q) hit = kept_geometry_[size_t(3 * j + q)] == geometry[3 * i + q];
        still_[size_t(i)] = still;
        hit_[size_t(i)] = hit;
        if (!hit) miss_.push_back(i);
    }
    const int misses = int(miss_.size());
    miss_hist_.resize(size_t(misses) * t * 4);
    miss_geometry_.resize(size_t(misses) * 3);
    miss_ref_.resize(size_t(misses) * 2);
    miss_enc_.resize(size_t(misses) * e);
    for (int q = 0; q < misses; ++q) {
        const int i = miss_[size_t(q)];
        std::copy(hist_.begin() + long(size_t(i) * t * 4), hist_.begin() + long(size_t(i + 1) * t * 4), miss_hist_.begin() + long(size_t(q) * t * 4));
        if (geometry) std::copy(geometry + 3 * i, geometry + 3 * i + 3, miss_geometry_.begin() + 3 * q);
        miss_ref_[size_t(2 * q)] = ref_[size_t(2 * i)];
        miss_ref_[size_t(2 * q + 1)] = ref_[size_t(2 * i + 1)];
    }
    if (misses) barrier_.encode(miss_hist_.data(), misses, geometry ? miss_geometry_.data() : nullptr, 3, miss_ref_.data(), miss_enc_.data());
    for (int q = 0; q < misses; ++q) {
        const int i = miss_[size_t(q)], j = which_[size_t(i)];
        std::copy(miss_enc_.begin() + long(size_t(q) * e), miss_enc_.begin() + long(size_t(q + 1) * e), enc_.begin() + long(size_t(i) * e));
        if (!still_[size_t(i)]) continue;
        kept_valid_[size_t(j)] = 1;  // at rest: its encoding stands while it stays so
        std::copy(miss_enc_.begin() + long(size_t(q) * e), miss_enc_.begin() + long(size_t(q) * e + h), kept_h_.begin() + long(size_t(j) * h));
        for (int k = 0; k < t; ++k) {
            kept_key_[(size_t(j) * t + k) * 2] = miss_hist_[(size_t(q) * t + k) * 4 + 2];
            kept_key_[(size_t(j) * t + k) * 2 + 1] = miss_hist_[(size_t(q) * t + k) * 4 + 3];
        }
        if (geometry) std::copy(geometry + 3 * i, geometry + 3 * i + 3, kept_geometry_.begin() + 3 * j);
    }
    for (int i = 0; i < m; ++i) {
        if (!hit_[size_t(i)]) continue;
        const int j = which_[size_t(i)];
        float* row = enc_.data() + size_t(i) * e;
        std::copy(kept_h_.begin() + long(size_t(j) * h), kept_h_.begin() + long(size_t(j + 1) * h), row);
        if (barrier_.canonical) barrier_.still_frame(ref_.data() + 2 * i, row + h);
    }
}

// B (rows, c) of c moves (the filter's `_scores`): the barrier's rows, then each unknown object's
// `tracks.approach` row; false when a value is not finite.
bool Filter::score(const double* moves, int c, double* out) {
    const int m = n_known_, rows = int(which_.size());
    const double factor = 1.0 + s_.lead;
    robots_.resize(size_t(m) * size_t(c) * 2);
    part_.resize(size_t(m) * size_t(c));
    for (int i = 0; i < m; ++i)
        for (int k = 0; k < c; ++k) {
            const double ux = s_.lead == 0 ? moves[2 * k] : moves[2 * k] * factor, uy = s_.lead == 0 ? moves[2 * k + 1] : moves[2 * k + 1] * factor;
            robots_[(size_t(i) * c + size_t(k)) * 2] = float(robot_[0] + ux - origin_[size_t(2 * i)]);
            robots_[(size_t(i) * c + size_t(k)) * 2 + 1] = float(robot_[1] + uy - origin_[size_t(2 * i + 1)]);
        }
    if (m) barrier_.score(enc_.data(), m, robots_.data(), c, part_.data());
    for (size_t q = 0; q < size_t(m) * size_t(c); ++q) out[q] = double(part_[q]);
    for (int r = m; r < rows; ++r) {
        const double* at = last_.data() + size_t(4 * which_[size_t(r)]);
        const double now = std::sqrt((robot_[0] - at[0]) * (robot_[0] - at[0]) + (robot_[1] - at[1]) * (robot_[1] - at[1]));
        for (int k = 0; k < c; ++k) {
            const double ux = s_.lead == 0 ? moves[2 * k] : moves[2 * k] * factor, uy = s_.lead == 0 ? moves[2 * k + 1] : moves[2 * k + 1] * factor;
            const double dx = robot_[0] + ux - at[0], dy = robot_[1] + uy - at[1];
            out[size_t(r) * c + size_t(k)] = s_.margin + (std::sqrt(dx * dx + dy * dy) - now);
        }
    }
    for (size_t q = 0; q < size_t(rows) * size_t(c); ++q)
        if (!std::isfinite(out[q])) return false;
    return true;
}

// -- the choice (runtime/candidates.py) --------------------------------------------------------------

namespace {

// _best: the candidate of largest B among `among` (of `count` moves, by index into b/distance); of
// equal B the nearest u; then the first.
int best_of(const double* b, const double* distance, const std::vector<int>& idx, const std::vector<char>& among) {
    double top = -INF;
    for (size_t k = 0; k < idx.size(); ++k)
        if (among[k]) top = std::max(top, b[idx[k]]);
    int pick = 0;
    double nearest = INF;
    for (size_t k = 0; k < idx.size(); ++k)
        if (among[k] && b[idx[k]] >= top && distance[idx[k]] < nearest) { nearest = distance[idx[k]]; pick = int(k); }
    return pick;
}

}  // namespace

// Score the grid nearest u first (score_nearest_first), then `decide`; the index of the move taken.
int Filter::decide(const double* u, double& b_nominal, bool& kept, bool& fallback, int& n_scored, bool& finite) {
    const int directions = s_.candidates / s_.lengths, c = 2 + s_.candidates, rows = int(which_.size());
    cand_.resize(size_t(c) * 2);
    const double heading = (u[0] != 0 || u[1] != 0) ? std::atan2(u[1], u[0]) : 0.0;
    cand_[0] = u[0]; cand_[1] = u[1]; cand_[2] = 0; cand_[3] = 0;
    for (int d = 0; d < directions; ++d) {
        const double angle = heading + double(d) * (2 * PI / directions);
        for (int l = 0; l < s_.lengths; ++l) {
            const double step = s_.max_step * double(l + 1) / s_.lengths;
            cand_[size_t(2 * (2 + d * s_.lengths + l))] = std::cos(angle) * step;
            cand_[size_t(2 * (2 + d * s_.lengths + l) + 1)] = std::sin(angle) * step;
        }
    }
    dist_.resize(size_t(c));
    for (int k = 0; k < c; ++k) {
        const double gx = cand_[size_t(2 * k)] - u[0], gy = cand_[size_t(2 * k + 1)] - u[1];
        dist_[size_t(k)] = std::sqrt(gx * gx + gy * gy);
    }
    order_.resize(size_t(c));
    for (int k = 0; k < c; ++k) order_[size_t(k)] = k;
    for (int k = 1; k < c; ++k) {  // a stable insertion sort by distance (np.argsort kind="stable"; std::stable_sort allocates)
        const int v = order_[size_t(k)];
        int q = k;
        for (; q > 0 && dist_[size_t(order_[size_t(q - 1)])] > dist_[size_t(v)]; --q) order_[size_t(q)] = order_[size_t(q - 1)];
        order_[size_t(q)] = v;
    }
    done_.assign(size_t(c), 0);
    b_.assign(size_t(c), -INF);
    scores_.resize(size_t(rows) * size_t(c));
    robots_moves_.resize(size_t(c) * 2);
    batch_scores_.resize(size_t(rows) * size_t(c));
    begin();
    const int plan_size = fell_back_ ? 1 : 3;
    int start = 0, call = 0;
    bool have_nominal = false;
    finite = true;
    while (true) {
        const int size = call < plan_size ? BATCHES[call] : c;
        ++call;
        const int stop = std::min(c, start + size), width = stop - start;
        for (int q = 0; q < width; ++q) {
            robots_moves_[size_t(2 * q)] = cand_[size_t(2 * order_[size_t(start + q)])];
            robots_moves_[size_t(2 * q + 1)] = cand_[size_t(2 * order_[size_t(start + q)] + 1)];
        }
        if (!score(robots_moves_.data(), width, batch_scores_.data())) { finite = false; return 0; }
        for (int q = 0; q < width; ++q) {
            const int k = order_[size_t(start + q)];
            double least = INF;
            for (int r = 0; r < rows; ++r) {
                const double v = batch_scores_[size_t(r) * width + size_t(q)];
                scores_[size_t(r) * c + size_t(k)] = v;
                least = std::min(least, v);
            }
            done_[size_t(k)] = 1;
            b_[size_t(k)] = least;
        }
        start = stop;
        if (!have_nominal) {
            have_nominal = true;
            b_nominal = b_[0];
            if (b_nominal >= s_.margin) break;
        }
        if (start == c) break;
        double nearest_safe = INF;
        for (int k = 0; k < c; ++k)
            if (b_[size_t(k)] >= s_.margin) nearest_safe = std::min(nearest_safe, dist_[size_t(k)]);
        if (nearest_safe < INF && dist_[size_t(order_[size_t(start)])] > nearest_safe + NEAR) break;
    }
    return choose(u, b_nominal, kept, fallback, n_scored);
}

// candidates.decide and choose, over the scored moves in the grid's order.
int Filter::choose(const double* u, double b_nominal, bool& kept, bool& fallback, int& n_scored) {
    const int c = 2 + s_.candidates, rows = int(which_.size());
    scored_.clear();
    for (int k = 0; k < c; ++k)
        if (done_[size_t(k)]) scored_.push_back(k);
    n_scored = int(scored_.size());
    kept = b_nominal >= s_.margin;
    fallback = false;
    if (kept) return 0;
    const size_t s = scored_.size();
    mask_.assign(s, 0);
    bool any_safe = false;
    double nearest = INF;
    for (size_t q = 0; q < s; ++q)
        if (b_[size_t(scored_[q])] >= s_.margin) { any_safe = true; nearest = std::min(nearest, dist_[size_t(scored_[q])]); }
    if (any_safe) {
        if (!s_.ties_barrier) {
            int pick = 0;
            double best = INF;
            for (size_t q = 0; q < s; ++q)
                if (b_[size_t(scored_[q])] >= s_.margin && dist_[size_t(scored_[q])] < best) { best = dist_[size_t(scored_[q])]; pick = int(q); }
            return scored_[size_t(pick)];
        }
        for (size_t q = 0; q < s; ++q) mask_[q] = b_[size_t(scored_[q])] >= s_.margin && dist_[size_t(scored_[q])] <= nearest + NEAR;
        return scored_[size_t(best_of(b_.data(), dist_.data(), scored_, mask_))];
    }
    fallback = true;
    for (size_t q = 0; q < s; ++q) {  // the moves that approach no unknown object (tracks.approach rows)
        bool permitted = true;
        for (int r = n_known_; r < rows; ++r) permitted = permitted && scores_[size_t(r) * c + size_t(scored_[q])] >= s_.margin - SLACK;
        mask_[q] = permitted;
    }
    if (!s_.fallback_no_retreat) {
        if (!s_.ties_barrier) {
            int pick = 0;
            double best = -INF;
            bool any = false;
            for (size_t q = 0; q < s; ++q)
                if (mask_[q] && (!any || b_[size_t(scored_[q])] > best)) { best = b_[size_t(scored_[q])]; pick = int(q); any = true; }
            return scored_[size_t(pick)];
        }
        return scored_[size_t(best_of(b_.data(), dist_.data(), scored_, mask_))];
    }
    const double reach = std::sqrt(u[0] * u[0] + u[1] * u[1]) + NEAR;
    for (size_t q = 0; q < s; ++q) mask_[q] = mask_[q] && dist_[size_t(scored_[q])] <= reach;
    return scored_[size_t(best_of(b_.data(), dist_.data(), scored_, mask_))];
}

// -- the step (SafetyFilter.step) ----------------------------------------------------------------------

void Filter::info_defaults(dcbf_info* info, double period) const {
    std::memset(info, 0, sizeof *info);
    info->b_global = INF;
    info->b_nominal = INF;
    info->binding_object = -1;
    info->control_period = s_.control_period > 0 ? s_.control_period : period;
    if (!complete_) {  // ObservedObjects.perceived
        for (size_t j = 0; j < seen_at_.size(); ++j) {
            const bool unseen = !std::isfinite(seen_at_[j]);
            info->n_unseen += unseen;
            info->n_missing += !seen_[j] && !unseen;
            info->n_unknown += unknown_[j] != 0;
        }
    }
}

namespace {

void refuse(dcbf_info* info, const std::string& why) {
    info->untrusted = 1;
    std::snprintf(info->reason, sizeof info->reason, "%s", why.c_str());
}

}  // namespace

void Filter::step(double time, const double* robot, const double* objects, int n, const double* u_nom, const double* sizes, double push_height,
                  double* u_safe, dcbf_info* info) {
    u_safe[0] = u_safe[1] = 0.0;
    std::string why;
    double period = measured_;
    if (!read(time, robot, objects, n, u_nom, sizes, push_height, why)) {  // SafetyFilter._keep_history
        std::string unused;
        bool restarted = true;
        if (n >= 0 && (n == 0 || objects != nullptr) && objects_readable(objects, n, unused) && (std::isnan(time) || (std::isfinite(time) && std::fabs(time) <= TIME_BOUND)))
            restarted = push(std::isnan(time) ? steps_ * (s_.control_period > 0 ? s_.control_period : s_.period) : time, objects, n, period);
        else
            drop();
        info_defaults(info, measured_);
        info->history_reset = restarted;
        refuse(info, why);
        return;
    }
    have_geometry_ = barrier_.geometry_columns > 0 && n > 0;
    if (have_geometry_) {
        geometry_.resize(size_t(3 * n));
        for (int j = 0; j < n; ++j) {
            geometry_[size_t(3 * j)] = float(sizes[2 * j]);
            geometry_[size_t(3 * j + 1)] = float(sizes[2 * j + 1]);
            geometry_[size_t(3 * j + 2)] = float(push_height);
        }
    }
    const bool had = count_ > 0;
    const double previous = had ? stamps_[slot(head_, count_ - 1, cap_)] : 0.0;
    const double now = std::isnan(time) ? steps_ * (s_.control_period > 0 ? s_.control_period : s_.period) : time;
    const bool restarted = push(now, objects, n, period);
    bool all_unseen = n > 0;
    for (int j = 0; j < n && all_unseen; ++j) all_unseen = !std::isfinite(seen_at_[size_t(j)]);
    info_defaults(info, period);
    info->history_reset = restarted;
    if (!std::isnan(time) && had && !restarted && std::fabs(time - previous) <= MATCH) {
        refuse(info, "time did not advance from the last step's; expected a later time (no move: no time passed)");
        return;
    }
    if (all_unseen) {
        refuse(info, "none of the objects has been seen since the episode began (every row NaN); expected states, or N = 0 for an empty table");
        return;
    }
    const double scale = is_close(period, s_.period) ? 1.0 : std::max(1.0, s_.period / period);
    double u[2] = {u_nom[0] * scale, u_nom[1] * scale};
    const double shrink = std::min(1.0, s_.max_step / std::max(std::sqrt(u[0] * u[0] + u[1] * u[1]), 1e-12));  // candidates.clip_to
    u[0] *= shrink;
    u[1] *= shrink;
    robot_[0] = robot[0];
    robot_[1] = robot[1];
    evaluated(robot);
    info->n_out_of_reach = n_beyond_;
    if (which_.empty()) {
        info->nominal_kept = 1;
        u_safe[0] = u[0] / scale;
        u_safe[1] = u[1] / scale;
        return;
    }
    double b_nominal = INF;
    bool kept = false, fallback = false, finite = true;
    int n_scored = 0;
    const int best = decide(u, b_nominal, kept, fallback, n_scored, finite);
    info->n_objects_evaluated = int(which_.size());
    if (!finite) {
        refuse(info, "the barrier returned a non-finite value");
        return;
    }
    fell_back_ = fallback;
    const int c = 2 + s_.candidates;
    int binding = 0;
    for (int r = 1; r < int(which_.size()); ++r)
        if (scores_[size_t(r) * c + size_t(best)] < scores_[size_t(binding) * c + size_t(best)]) binding = r;
    info->b_nominal = b_nominal;
    info->b_global = kept ? b_nominal : b_[size_t(best)];
    info->nominal_kept = kept;
    info->fallback = fallback;
    info->binding_object = which_[size_t(binding)];
    info->n_candidates = n_scored;
    const double* move = kept ? u : cand_.data() + 2 * best;
    u_safe[0] = move[0] / scale;
    u_safe[1] = move[1] / scale;
}

}  // namespace dcbf
