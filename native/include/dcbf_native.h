/* dcbf_native: the learned contact barrier of dcbf_zoo, in C++17 with no dependency beyond the
 * standard library, behind a C interface (so that a C or C++ control loop links it, and Python
 * loads it with ctypes).
 *
 * A barrier is opened from an exported folder (`dcbf export-onnx --barrier NAME --out DIR`, whose
 * export.json lists every file with its SHA-256: each is checked before anything is read) or from a
 * safetensors file of the zoo's cards (model.safetensors: its tensors and its config in the header's
 * metadata). It answers in two halves, as the Python barrier does:
 *
 *   dcbf_encode: M histories (M, T, 4) x, y, z, tilt, each in the frame of its oldest planar position,
 *                float32 (and (M, G) geometry for a barrier that reads it; (M, 2) the robot now in each
 *                object's frame for a barrier in the canonical frame) -> encodings (M, E);
 *   dcbf_score:  encodings (M, E) and robot positions (M, C, 2) in each object's frame -> B (M, C).
 *
 * Buffers grow to the largest call seen and are then reused: after the first call of a given size
 * (or after dcbf_reserve) no call allocates. One thread; a barrier is not to be used from two
 * threads at once. Every function returns 0 on success and a non-zero code otherwise, with the
 * reason in dcbf_last_error.
 */
#ifndef DCBF_NATIVE_H
#define DCBF_NATIVE_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct dcbf_barrier dcbf_barrier;

#define DCBF_ABI_VERSION 1

int dcbf_abi_version(void);

/* Open the exported folder `folder` (export.json's checksums verified, weights.safetensors read).
 * NULL on failure, with the reason written to `error` (`error_size` bytes, may be 0). */
dcbf_barrier* dcbf_open_export(const char* folder, char* error, size_t error_size);

/* Open a barrier from the bytes of a safetensors file whose metadata holds `dcbf.config` (a card's
 * model.safetensors). `expected_sha256` ("sha256:<hex>" or NULL) is checked against the bytes. */
dcbf_barrier* dcbf_open_safetensors(const unsigned char* data, size_t size, const char* expected_sha256, char* error, size_t error_size);

void dcbf_close(dcbf_barrier* barrier);

const char* dcbf_last_error(const dcbf_barrier* barrier);

/* The barrier's sizes: T (history), H (the history encoder's state), E (an encoding's width: H, or
 * H + 6 in the canonical frame), G (geometry columns read: 0, 3 or 6), whether it is canonical. */
int dcbf_shape(const dcbf_barrier* barrier, int* history, int* hidden, int* encoding_width, int* geometry_columns, int* canonical);

/* Make room for calls of up to `objects` histories and `candidates` moves each: later calls within
 * these sizes allocate nothing. */
int dcbf_reserve(dcbf_barrier* barrier, int objects, int candidates);

/* Encodings (M, E) of M histories (M, T, 4); `geometry` (M, geometry_columns) or NULL when G = 0;
 * `reference` (M, 2) or NULL when not canonical. */
int dcbf_encode(dcbf_barrier* barrier, const float* history, int m, const float* geometry, int geometry_columns,
                const float* reference, float* encoding);

/* B (M, C) of robot positions (M, C, 2) against encodings (M, E). */
int dcbf_score(dcbf_barrier* barrier, const float* encoding, int m, const float* robot, int c, float* b);

/* ---- the filter's step (dcbf_zoo.runtime.SafetyFilter.step), around a barrier ---------------------
 * Histories kept at the barrier's period P from time-stamped states (a loop may call at any period:
 * a move commanded for p < P is judged as P of travel at its speed), objects missing from an
 * observation (a row of NaN) carried for hold_missing seconds and then unknown, the objects asked
 * about (near the robot, or moving within its reach), u judged and, when refused, the candidate grid
 * scored nearest u first with the card's tie and fallback rules. Input that cannot be trusted gives
 * the zero move and says why. Not here (the Python filter's): the noise meter (noisy states are read
 * as exact ones), the envelope's warnings, `explain`. */
typedef struct dcbf_filter dcbf_filter;

typedef struct {
    double b_global, b_nominal, control_period;
    int nominal_kept, fallback, binding_object, n_objects_evaluated, n_out_of_reach, n_candidates;
    int history_reset, n_missing, n_unknown, n_unseen;
    int untrusted;    /* 0: the step was taken; 1: the zero move, `reason` says why */
    char reason[256];
} dcbf_info;

/* A filter on the exported folder `folder` (its barrier, the card's filter_defaults, envelope and reach). */
dcbf_filter* dcbf_filter_open(const char* folder, char* error, size_t error_size);

/* A filter on `barrier` (which must outlive it) with settings as JSON: {"filter": filter_defaults,
 * "envelope": envelope, "reach": {"distance", "ee_radius", "object_radius"}} (export.json's keys). */
dcbf_filter* dcbf_filter_new(dcbf_barrier* barrier, const char* settings_json, char* error, size_t error_size);

void dcbf_filter_close(dcbf_filter* filter);
const char* dcbf_filter_last_error(const dcbf_filter* filter);

/* Forget every history (an episode's start). */
int dcbf_filter_reset(dcbf_filter* filter);

/* Make room for `objects` objects: steps with at most these allocate nothing (at a steady period). */
int dcbf_filter_reserve(dcbf_filter* filter, int objects);

/* u_safe (2) and info for one step. time: seconds (NaN: none given, the steps counted at the period);
 * robot (2); objects (n, 4) x, y, z, tilt (a NaN row: not seen); u_nom (2); sizes (n, 2) radius and
 * height or NULL; push_height (m, NaN: none). */
int dcbf_filter_step(dcbf_filter* filter, double time, const double* robot, const double* objects, int n, const double* u_nom,
                     const double* sizes, double push_height, double* u_safe, dcbf_info* info);

/* SHA-256 of bytes as "sha256:<64 hex>" into out (at least 72 bytes). For tests. */
int dcbf_sha256(const unsigned char* data, size_t size, char* out, size_t out_size);

#ifdef __cplusplus
}
#endif

#endif
