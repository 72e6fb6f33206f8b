// The filter's step (dcbf_zoo.runtime.SafetyFilter.step) around the barrier, in float64 as the Python
// filter takes it: histories kept at the barrier's period P from time-stamped states, objects missing
// from an observation carried then unknown, the objects asked about (near, or moving within reach),
// u judged and, when refused, the candidate grid scored nearest u first, the tie and fallback rules.
// What it leaves to the Python filter: the noise meter (noisy states are read as exact ones), the
// envelope's warnings, and `explain`.
#pragma once

#include <string>
#include <vector>

#include "barrier.hpp"
#include "dcbf_native.h"

namespace dcbf {

struct Settings {
    double radius = 0.3, motion_tolerance = 0.002, tilt_tolerance_deg = 1.0, max_step = 0.01, margin = 0.0, lead = 0.0;
    int candidates = 64, lengths = 4;
    double control_period = 0.0;  // 0: measured from the stamps (FilterConfig.control_period None)
    bool ties_barrier = true, fallback_no_retreat = true;
    double hold_missing = 0.2;
    double period = 0.04;  // the barrier's own P (the card's envelope)
    double reach = 0.26, ee_radius = 0.02, object_radius = 0.06;  // runtime.reach.Reach
    bool reach_known = true;
};

// Settings from {"filter": filter_defaults, "envelope": envelope, "reach": {...}} (export.json's keys).
Settings settings_from(const Json& values);

class Filter {
public:
    Filter(Barrier& barrier, const Settings& settings);
    void reset();
    void reserve(int objects);
    // One step; `time` NaN: none given; `sizes` null: none; `push_height` NaN: none.
    void step(double time, const double* robot, const double* objects, int n, const double* u_nom, const double* sizes, double push_height,
              double* u_safe, dcbf_info* info);

private:
    Barrier& barrier_;
    Settings s_;
    int t_;
    // stamped states: a ring of up to cap_ stamps of n_ objects, oldest at head_
    int n_ = -1, cap_ = 0, head_ = 0, count_ = 0, steps_ = 0;
    std::vector<double> stamps_, states_;
    std::vector<double> window_;  // (T, N, 4) float64, backfilled
    double measured_ = 0.0;
    // tracks
    std::vector<double> last_, seen_at_;
    std::vector<char> seen_, unknown_;
    bool complete_ = true;
    int n_track_ = -1;
    std::vector<double> kept_;
    double track_time_ = 0.0;
    bool track_time_set_ = false;
    std::vector<float> geometry_;
    bool have_geometry_ = false;
    bool fell_back_ = false;
    // step scratch
    std::vector<int> which_, lost_, order_, scored_;
    std::vector<double> cand_, dist_, b_, scores_, origin_;
    std::vector<char> done_, mask_;
    std::vector<double> robots_moves_, batch_scores_;
    std::vector<float> part_geometry_;
    std::vector<float> hist_, ref_, enc_, robots_, part_;
    int n_known_ = 0, n_beyond_ = 0;
    // encodings kept for objects at rest (barriers/scoring.py): by object, the history encoder's state
    // and the height, tilt and geometry it was encoded with
    std::vector<float> kept_h_, kept_key_, kept_geometry_, miss_hist_, miss_geometry_, miss_ref_, miss_enc_;
    std::vector<char> kept_valid_, hit_, still_;
    std::vector<int> miss_;
    void forget() { std::fill(kept_valid_.begin(), kept_valid_.end(), 0); }
    void encode_known();
    double robot_[2] = {0, 0};

    bool read(double time, const double* robot, const double* objects, int n, const double* u, const double* sizes, double push_height,
              std::string& why);
    bool push(double now, const double* objects, int n, double& period);
    bool push_states(double now, const double* objects, int n);
    void grow();
    void drop() { count_ = 0; }
    void track(double now, const double* objects, int n, std::vector<double>& kept);
    void build_window();
    void evaluated(const double* robot);
    void begin();
    bool score(const double* moves, int c, double* out);  // (rows, c) into out; false: not finite
    int decide(const double* u, double& b_nominal, bool& kept, bool& fallback, int& n_scored, bool& finite);
    int choose(const double* u, double b_nominal, bool& kept, bool& fallback, int& n_scored);
    void info_defaults(dcbf_info* info, double period) const;
};

}  // namespace dcbf
