// The paper's barrier (dcbf_zoo.barriers.modeling_dcbf.DenseContactBarrier) in float32: features of
// each object's history, the canonical frame, normalisation, the LSTM history encoder, the robot
// encoder and the fusion head, computed as torch computes them (to float error: torch's kernels may
// sum in another order, and exp is a polynomial here).
#pragma once

#include <string>
#include <vector>

#include "json.hpp"

namespace dcbf {

// A linear layer, its weight kept transposed (in, out) so that a row's outputs are summed along
// contiguous memory.
struct Dense {
    int in = 0, out = 0;
    std::vector<float> wt;    // (in, out)
    std::vector<float> bias;  // (out,), zeros when the layer has none
};

struct LstmLayer {
    int in = 0, hidden = 0;
    std::vector<float> wt_ih;  // (in, 4H) transposed, gates i, f, g, o
    std::vector<float> wt_hh;  // (H, 4H)
    std::vector<float> bias;   // (4H,) b_ih + b_hh
    Dense gates;               // both at once: [x, h] (in + H) -> the four gates (4H), for a batch of objects
};

struct Tensor {
    std::vector<long> shape;
    std::vector<float> values;
};

class Barrier {
public:
    // From the safetensors bytes and the barrier's config (its `dcbf.config`); throws naming what is wrong.
    Barrier(const std::vector<Tensor>& tensors, const std::vector<std::string>& names, const Json& config);

    int history = 0, hidden = 0, encoding_width = 0, geometry_columns = 0;
    bool canonical = false;

    void reserve(int objects, int candidates);
    int lstm_layers() const { return int(lstm_.size()); }
    // The canonical frame (6) of an object at rest (mirror sign 0) given the robot in its frame (2).
    static void still_frame(const float* reference, float* frame);
    void encode(const float* history, int m, const float* geometry, int columns, const float* reference, float* encoding);
    void score(const float* encoding, int m, const float* robot, int c, float* b);

private:
    std::vector<std::string> features_;
    std::vector<float> object_mean_, object_std_, robot_mean_, robot_std_;
    std::vector<LstmLayer> lstm_;
    std::vector<Dense> robot_encoder_, head_;
    Dense head_history_;  // the head's first layer's columns that act on the encoding (no bias)
    int robot_inputs_ = 2;
    // scratch, grown to the largest call and reused
    std::vector<float> values_, frame_, gates_, h_, c_, seq_, xin_, pairs_a_, pairs_b_, from_history_;
    int seq_width_ = 0;
    void grow_encode(int objects);

    void features(const float* hist, const float* geometry, int columns, const float* reference, float* out, float* frame);
    void lstm_layer(const LstmLayer& layer, int m, bool last);
    void run_pairs(const float* encoding, int m, const float* robot, int c, float* b);
};

}  // namespace dcbf
