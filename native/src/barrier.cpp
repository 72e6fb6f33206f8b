// The barrier's arithmetic (barrier.hpp). Shapes follow modeling_dcbf.py: an object's history
// (T, 4) becomes (T, F) features, in the canonical frame (T, F + 1) with the frame's six numbers
// kept; the LSTM's last state (H) and the frame make the encoding (E); each robot position is read
// in its object's frame, encoded, and fused with the encoding's share of the head's first layer.
#include "barrier.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <map>
#include <stdexcept>

namespace dcbf {

namespace {

const float LATERAL_SCALE = 0.005f;  // barriers/frames.py
const int FRAME_WIDTH = 6;

// e^x for float32 to about one ulp, branch-free so that loops over it vectorise: x = n ln2 + r with
// |r| <= ln2 / 2, e^r by its Taylor series to r^7, 2^n put into the exponent bits.
inline float exp_approx(float x) {
    x = std::min(std::max(x, -87.0f), 88.0f);
    const float shift = 12582912.0f;  // 1.5 * 2^23: adding and removing it rounds to an integer
    float n = (x * 1.44269504088896341f + shift) - shift;
    float r = x - n * 0.693359375f + n * 2.12194440e-4f;
    float p = 1.0f / 5040.0f;
    p = p * r + 1.0f / 720.0f;
    p = p * r + 1.0f / 120.0f;
    p = p * r + 1.0f / 24.0f;
    p = p * r + 1.0f / 6.0f;
    p = p * r + 0.5f;
    p = p * r + 1.0f;
    p = p * r + 1.0f;
    int32_t bits = (int32_t(n) + 127) << 23;
    float scale;
    std::memcpy(&scale, &bits, sizeof scale);
    return p * scale;
}

inline float sigmoid(float x) { return 1.0f / (1.0f + exp_approx(-x)); }
inline float silu(float x) { return x / (1.0f + exp_approx(-x)); }
inline float tanh_approx(float x) { return 2.0f / (1.0f + exp_approx(-2.0f * x)) - 1.0f; }

// R rows by CH outputs of y = x W^T + b from column `oc` on, the accumulators held in registers.
const int BLOCK = 8, CHUNK = 32;
template <int R, int CH>
void tile(const Dense& layer, const float* __restrict x, float* __restrict y, int oc) {
    const int in = layer.in, out = layer.out;
    float acc[R][CH];
    for (int r = 0; r < R; ++r)
        for (int o = 0; o < CH; ++o) acc[r][o] = layer.bias[size_t(oc + o)];
    for (int i = 0; i < in; ++i) {
        const float* __restrict w = layer.wt.data() + size_t(i) * out + oc;
        for (int r = 0; r < R; ++r) {
            const float xi = x[size_t(r) * in + i];
            for (int o = 0; o < CH; ++o) acc[r][o] += xi * w[o];
        }
    }
    for (int r = 0; r < R; ++r)
        for (int o = 0; o < CH; ++o) y[size_t(r) * out + oc + o] = acc[r][o];
}

// One row of y = x W^T + b, any width (the head's last layer: one output). With one output, the sum
// runs in eight interleaved partial sums (one vector's lanes), added at the end.
void row_any(const Dense& layer, const float* __restrict x, float* __restrict y) {
    if (layer.out == 1 && layer.in % 8 == 0) {
        const float* __restrict w = layer.wt.data();
        float acc[8] = {0, 0, 0, 0, 0, 0, 0, 0};
        for (int i = 0; i < layer.in; i += 8)
            for (int j = 0; j < 8; ++j) acc[j] += x[i + j] * w[i + j];
        y[0] = layer.bias[0] + (((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7])));
        return;
    }
    for (int o = 0; o < layer.out; ++o) y[o] = layer.bias[size_t(o)];
    for (int i = 0; i < layer.in; ++i)
        for (int o = 0; o < layer.out; ++o) y[o] += x[i] * layer.wt[size_t(i) * layer.out + o];
}

// y (rows, out) = x (rows, in) W^T + b, W kept transposed; silu after when `activate`.
void apply(const Dense& layer, const float* x, int rows, float* y, bool activate) {
    const int in = layer.in, out = layer.out;
    if (out % CHUNK == 0) {
        int r = 0;
        for (; r + BLOCK <= rows; r += BLOCK)
            for (int oc = 0; oc < out; oc += CHUNK) tile<BLOCK, CHUNK>(layer, x + size_t(r) * in, y + size_t(r) * out, oc);
        for (; r + BLOCK / 2 <= rows; r += BLOCK / 2)
            for (int oc = 0; oc < out; oc += CHUNK) tile<BLOCK / 2, CHUNK>(layer, x + size_t(r) * in, y + size_t(r) * out, oc);
        for (; r < rows; ++r)
            for (int oc = 0; oc < out; oc += CHUNK) tile<1, CHUNK>(layer, x + size_t(r) * in, y + size_t(r) * out, oc);
    } else {
        for (int r = 0; r < rows; ++r) row_any(layer, x + size_t(r) * in, y + size_t(r) * out);
    }
    if (activate) {
        float* __restrict v = y;
        const size_t n = size_t(rows) * out;
        for (size_t k = 0; k < n; ++k) v[k] = silu(v[k]);
    }
}

std::vector<float> transpose(const Tensor& t) {
    const long rows = t.shape[0], cols = t.shape[1];
    std::vector<float> out(size_t(rows * cols));
    for (long r = 0; r < rows; ++r)
        for (long c = 0; c < cols; ++c) out[size_t(c * rows + r)] = t.values[size_t(r * cols + c)];
    return out;
}

struct Named {
    const std::vector<Tensor>& tensors;
    std::map<std::string, size_t> index;

    Named(const std::vector<Tensor>& t, const std::vector<std::string>& names) : tensors(t) {
        for (size_t k = 0; k < names.size(); ++k) index[names[k]] = k;
    }
    bool has(const std::string& name) const { return index.count(name) > 0; }
    const Tensor& get(const std::string& name, size_t dims) const {
        auto found = index.find(name);
        if (found == index.end()) throw std::runtime_error("the weights hold no tensor '" + name + "'; expected the dcbf-lstm barrier's state dict");
        const Tensor& t = tensors[found->second];
        if (t.shape.size() != dims) throw std::runtime_error("tensor '" + name + "' has " + std::to_string(t.shape.size()) + " dimensions; expected " + std::to_string(dims));
        return t;
    }
};

Dense dense(const Named& w, const std::string& prefix) {
    const Tensor& weight = w.get(prefix + ".weight", 2);
    const Tensor& bias = w.get(prefix + ".bias", 1);
    if (bias.shape[0] != weight.shape[0]) throw std::runtime_error("tensor '" + prefix + ".bias' does not match its weight's rows");
    return Dense{int(weight.shape[1]), int(weight.shape[0]), transpose(weight), bias.values};
}

// The linear layers of an `mlp` (modeling_dcbf.mlp): modules 0, 2, 4, ... of `prefix`.
std::vector<Dense> layers(const Named& w, const std::string& prefix) {
    std::vector<Dense> out;
    for (int k = 0; w.has(prefix + "." + std::to_string(k) + ".weight"); k += 2) out.push_back(dense(w, prefix + "." + std::to_string(k)));
    if (out.empty()) throw std::runtime_error("the weights hold no layers '" + prefix + ".0'; expected the dcbf-lstm barrier's state dict");
    for (size_t k = 1; k < out.size(); ++k)
        if (out[k].in != out[k - 1].out) throw std::runtime_error("the layers of '" + prefix + "' do not chain");
    return out;
}

std::vector<float> vector_of(const Named& w, const std::string& name, long size) {
    const Tensor& t = w.get(name, 1);
    if (t.shape[0] != size) throw std::runtime_error("tensor '" + name + "' has " + std::to_string(t.shape[0]) + " values; expected " + std::to_string(size));
    return t.values;
}

const char* KNOWN[] = {"x", "y", "z", "dz", "tilt", "radius", "height", "push", "mass", "extent", "com"};

int columns_read(const std::vector<std::string>& names) {
    int need = 0;
    for (const auto& n : names) {
        if (n == "mass" || n == "extent" || n == "com") need = 6;
        else if ((n == "dz" || n == "radius" || n == "height" || n == "push") && need < 3) need = 3;
    }
    return need;
}

}  // namespace

Barrier::Barrier(const std::vector<Tensor>& tensors, const std::vector<std::string>& names, const Json& config) {
    Named w(tensors, names);
    history = int(config.at("history").number);
    canonical = config.has("frame") && config.at("frame").text == "canonical";
    if (config.has("frame") && config.at("frame").text != "canonical" && config.at("frame").text != "translate")
        throw std::runtime_error("config frame '" + config.at("frame").text + "'; expected 'translate' or 'canonical'");
    const Json& listed = config.at("object_features");
    for (const Json& item : listed.items) {
        if (std::find_if(std::begin(KNOWN), std::end(KNOWN), [&](const char* k) { return item.text == k; }) == std::end(KNOWN))
            throw std::runtime_error("config object_features names '" + item.text + "'; expected names of barriers/features.py KNOWN");
        features_.push_back(item.text);
    }
    if (features_.size() < 4 || features_[0] != "x" || features_[1] != "y")
        throw std::runtime_error("config object_features: expected the planar position (x, y) first and at least four features");
    if (config.has("robot_features") && config.at("robot_features").items.size() != 2)
        throw std::runtime_error("config robot_features: this library reads the robot's (x, y) only");
    geometry_columns = columns_read(features_);
    const int extra = canonical ? 1 : 0;
    const long n_obj = long(features_.size()) + extra;
    robot_inputs_ = 2 + extra;
    object_mean_ = vector_of(w, "object_mean", n_obj);
    object_std_ = vector_of(w, "object_std", n_obj);
    robot_mean_ = vector_of(w, "robot_mean", robot_inputs_);
    robot_std_ = vector_of(w, "robot_std", robot_inputs_);
    for (int k = 0; w.has("history_encoder.weight_ih_l" + std::to_string(k)); ++k) {
        const std::string s = std::to_string(k);
        const Tensor& ih = w.get("history_encoder.weight_ih_l" + s, 2);
        const Tensor& hh = w.get("history_encoder.weight_hh_l" + s, 2);
        LstmLayer layer{int(ih.shape[1]), int(hh.shape[1]), transpose(ih), transpose(hh), vector_of(w, "history_encoder.bias_ih_l" + s, ih.shape[0]), {}};
        std::vector<float> b_hh = vector_of(w, "history_encoder.bias_hh_l" + s, ih.shape[0]);
        for (size_t g = 0; g < layer.bias.size(); ++g) layer.bias[g] += b_hh[g];
        layer.gates = Dense{layer.in + layer.hidden, 4 * layer.hidden, layer.wt_ih, layer.bias};
        layer.gates.wt.insert(layer.gates.wt.end(), layer.wt_hh.begin(), layer.wt_hh.end());  // rows: x's, then h's
        if (ih.shape[0] != 4 * layer.hidden || hh.shape[0] != 4 * layer.hidden || layer.in != (k ? lstm_.back().hidden : n_obj))
            throw std::runtime_error("history_encoder layer " + s + ": shapes do not match an LSTM over the config's features");
        lstm_.push_back(std::move(layer));
    }
    if (lstm_.empty()) throw std::runtime_error("the weights hold no history_encoder.weight_ih_l0; expected the dcbf-lstm barrier's state dict");
    hidden = lstm_.back().hidden;
    encoding_width = hidden + (canonical ? FRAME_WIDTH : 0);
    robot_encoder_ = layers(w, "robot_encoder");
    head_ = layers(w, "head");
    if (robot_encoder_[0].in != robot_inputs_ || head_[0].in != hidden + robot_encoder_.back().out || head_.back().out != 1)
        throw std::runtime_error("robot_encoder and head: shapes do not match the history encoder's state and the robot's inputs");
    // split the head's first layer: rows 0..H-1 of its transposed weight act on the encoding
    Dense& first = head_[0];
    head_history_ = Dense{hidden, first.out, std::vector<float>(first.wt.begin(), first.wt.begin() + size_t(hidden) * first.out),
                          std::vector<float>(size_t(first.out), 0.0f)};
    first.wt.erase(first.wt.begin(), first.wt.begin() + size_t(hidden) * first.out);
    first.in -= hidden;
    reserve(1, 1);
}

void Barrier::reserve(int objects, int candidates) {
    size_t widest = size_t(robot_inputs_);
    for (const Dense& d : robot_encoder_) widest = std::max(widest, size_t(d.out));
    for (const Dense& d : head_) widest = std::max(widest, size_t(d.out));
    auto grow = [](std::vector<float>& v, size_t n) { if (v.size() < n) v.resize(n); };
    grow(pairs_a_, size_t(objects) * size_t(candidates) * widest);
    grow(pairs_b_, size_t(objects) * size_t(candidates) * widest);
    grow(from_history_, size_t(head_history_.out));
    grow_encode(objects);
}

// Room for encoding `objects` histories at once (grows only).
void Barrier::grow_encode(int objects) {
    const size_t t = size_t(history), f = features_.size() + 1, m = size_t(std::max(objects, 1));
    size_t width = f, gates = 0, state = 0;
    for (const LstmLayer& l : lstm_) {
        width = std::max(width, size_t(std::max(l.in, l.hidden)));
        gates = std::max(gates, size_t(4 * l.hidden));
        state = std::max(state, size_t(l.in + l.hidden));
    }
    seq_width_ = int(width);
    auto grow = [](std::vector<float>& v, size_t n) { if (v.size() < n) v.resize(n); };
    grow(values_, t * f);
    grow(frame_, FRAME_WIDTH);
    grow(seq_, t * m * width);
    grow(xin_, m * state);
    grow(gates_, m * gates);
    grow(h_, m * size_t(hidden));
    grow(c_, m * size_t(hidden));
}

// One object's (T, 4) history -> its normalised (T, F') features in `out` (row stride `stride`) and,
// in the canonical frame, the frame's six numbers (frames.canonical_planar).
void Barrier::features(const float* hist, const float* g, int columns, const float* reference, float* out, float* frame) {
    (void)columns;
    const int t_count = history, first = canonical ? 3 : 0;
    const int stride = int(features_.size()) + (canonical ? 1 : 0);
    for (int t = 0; t < t_count; ++t) {
        const float* s = hist + 4 * t;
        float* row = out + size_t(t) * stride;
        for (size_t k = canonical ? 2 : 0; k < features_.size(); ++k) {
            const std::string& n = features_[k];
            float v;
            if (n == "x") v = s[0];
            else if (n == "y") v = s[1];
            else if (n == "z") v = s[2];
            else if (n == "tilt") v = s[3];
            else if (n == "dz") v = s[2] - g[1] / 2.0f;
            else if (n == "radius") v = g[0];
            else if (n == "height") v = g[1];
            else if (n == "push") v = g[2] / g[1];
            else if (n == "mass") v = std::log10(g[3]);
            else if (n == "extent") v = g[4];
            else v = g[5] / g[1];  // com
            row[first + int(k) - (canonical ? 2 : 0)] = v;
        }
    }
    if (canonical) {
        const float norm = std::max(std::sqrt(reference[0] * reference[0] + reference[1] * reference[1]), 1e-12f);
        const float cs = reference[0] / norm, sn = reference[1] / norm;
        float lateral = 0.0f;
        for (int t = 0; t < t_count; ++t) lateral += -hist[4 * t] * sn + hist[4 * t + 1] * cs;
        lateral /= float(t_count);
        const float sign = lateral / std::sqrt(lateral * lateral + LATERAL_SCALE * LATERAL_SCALE);
        for (int t = 0; t < t_count; ++t) {
            const float x = hist[4 * t], y = hist[4 * t + 1];
            const float along = x * cs + y * sn, across = -x * sn + y * cs;
            float* row = out + size_t(t) * stride;
            row[0] = along;
            row[1] = std::fabs(across);
            row[2] = across * sign;
        }
        const float values[FRAME_WIDTH] = {cs, -sn, -sn * sign, sn, cs, cs * sign};
        std::memcpy(frame, values, sizeof values);
    }
    for (int t = 0; t < t_count; ++t)
        for (int k = 0; k < stride; ++k) out[size_t(t) * stride + k] = (out[size_t(t) * stride + k] - object_mean_[k]) / object_std_[k];
}

// One LSTM layer over the M sequences of seq_ ((T, M, width), from zero state), all objects a step at
// a time: [x_t, h] times both weights at once, then the gates; its outputs replace its inputs in seq_
// unless it is the `last` (whose final state stays in h_).
void Barrier::lstm_layer(const LstmLayer& l, int m, bool last) {
    const int hd = l.hidden, in = l.in, row = in + hd, width = seq_width_;
    std::fill(h_.begin(), h_.begin() + size_t(m) * hd, 0.0f);
    std::fill(c_.begin(), c_.begin() + size_t(m) * hd, 0.0f);
    for (int t = 0; t < history; ++t) {
        float* seq = seq_.data() + size_t(t) * m * width;
        for (int k = 0; k < m; ++k) {
            std::memcpy(xin_.data() + size_t(k) * row, seq + size_t(k) * width, sizeof(float) * in);
            std::memcpy(xin_.data() + size_t(k) * row + in, h_.data() + size_t(k) * hd, sizeof(float) * hd);
        }
        apply(l.gates, xin_.data(), m, gates_.data(), false);
        for (int k = 0; k < m; ++k) {
            const float* g = gates_.data() + size_t(k) * 4 * hd;
            float* c = c_.data() + size_t(k) * hd;
            float* h = h_.data() + size_t(k) * hd;
            for (int j = 0; j < hd; ++j) {
                const float in_gate = sigmoid(g[j]), forget = sigmoid(g[hd + j]), cell = tanh_approx(g[2 * hd + j]), out_gate = sigmoid(g[3 * hd + j]);
                c[j] = forget * c[j] + in_gate * cell;
                h[j] = out_gate * tanh_approx(c[j]);
            }
            if (!last) std::memcpy(seq + size_t(k) * width, h, sizeof(float) * hd);  // the next layer's input at t
        }
    }
}

void Barrier::encode(const float* hist, int m, const float* geometry, int columns, const float* reference, float* encoding) {
    if (geometry_columns && (geometry == nullptr || columns < geometry_columns))
        throw std::runtime_error("this barrier's features read " + std::to_string(geometry_columns) + " geometry columns; got " +
                                 (geometry ? std::to_string(columns) : std::string("none")));
    if (canonical && reference == nullptr)
        throw std::runtime_error("this barrier reads objects in the canonical frame: pass the robot now in each object's frame (M, 2)");
    grow_encode(m);
    const int f = int(features_.size()) + (canonical ? 1 : 0), width = seq_width_;
    for (int k = 0; k < m; ++k) {
        features(hist + size_t(k) * history * 4, geometry ? geometry + size_t(k) * columns : nullptr, columns,
                 reference ? reference + 2 * k : nullptr, values_.data(), frame_.data());
        for (int t = 0; t < history; ++t)
            std::memcpy(seq_.data() + (size_t(t) * m + size_t(k)) * width, values_.data() + size_t(t) * f, sizeof(float) * f);
        if (canonical) std::memcpy(encoding + size_t(k) * encoding_width + hidden, frame_.data(), sizeof(float) * FRAME_WIDTH);
    }
    for (size_t layer = 0; layer < lstm_.size(); ++layer) lstm_layer(lstm_[layer], m, layer + 1 == lstm_.size());
    for (int k = 0; k < m; ++k) std::memcpy(encoding + size_t(k) * encoding_width, h_.data() + size_t(k) * hidden, sizeof(float) * hidden);
}

void Barrier::still_frame(const float* reference, float* frame) {
    const float norm = std::max(std::sqrt(reference[0] * reference[0] + reference[1] * reference[1]), 1e-12f);
    const float cs = reference[0] / norm, sn = reference[1] / norm;
    const float values[FRAME_WIDTH] = {cs, -sn, 0.0f, sn, cs, 0.0f};  // scoring.still_frames
    std::memcpy(frame, values, sizeof values);
}

void Barrier::score(const float* encoding, int m, const float* robot, int c, float* b) {
    reserve(m, c);  // grows only past the largest call yet
    run_pairs(encoding, m, robot, c, b);
}

// Every (object, candidate) pair through the robot encoder and the head, in two ping-pong buffers.
void Barrier::run_pairs(const float* encoding, int m, const float* robot, int c, float* b) {
    const size_t pairs = size_t(m) * size_t(c);
    float* a = pairs_a_.data();
    float* z = pairs_b_.data();
    const int ri = robot_inputs_;
    for (int k = 0; k < m; ++k) {
        const float* f = encoding + size_t(k) * encoding_width + hidden;
        for (int j = 0; j < c; ++j) {
            const float* r = robot + (size_t(k) * c + j) * 2;
            float* in = a + (size_t(k) * c + j) * ri;
            if (canonical) {
                in[0] = r[0] * f[0] + r[1] * f[3];
                in[1] = std::fabs(r[0] * f[1] + r[1] * f[4]);
                in[2] = r[0] * f[2] + r[1] * f[5];
            } else {
                in[0] = r[0];
                in[1] = r[1];
            }
            for (int q = 0; q < ri; ++q) in[q] = (in[q] - robot_mean_[q]) / robot_std_[q];
        }
    }
    for (const Dense& layer : robot_encoder_) {
        apply(layer, a, int(pairs), z, true);
        std::swap(a, z);
    }
    const Dense& first = head_[0];
    apply(first, a, int(pairs), z, false);  // the robot's share, with the bias
    for (int k = 0; k < m; ++k) {
        apply(head_history_, encoding + size_t(k) * encoding_width, 1, from_history_.data(), false);
        const float* __restrict share = from_history_.data();
        for (int j = 0; j < c; ++j) {
            float* __restrict row = z + (size_t(k) * c + j) * first.out;
            for (int o = 0; o < first.out; ++o) row[o] = silu(row[o] + share[o]);
        }
    }
    std::swap(a, z);
    for (size_t k = 1; k < head_.size(); ++k) {
        apply(head_[k], a, int(pairs), z, k + 1 < head_.size());
        std::swap(a, z);
    }
    std::memcpy(b, a, sizeof(float) * pairs);
}

}  // namespace dcbf
