/* Every drone's theta* and observation row in one call each, for cinema_env.observation_native.
 *
 * The same operations in the same order as the Python code they replace (VirtualRail.frame,
 * VirtualRail.closest_theta's window, cinema_env.observation.observation_rows), compiled
 * without contraction into fused multiply-adds, so they return the same numbers.
 *
 * Arguments come as two tables written once by the Python side: `config` (integers) and
 * `buffers` (addresses of contiguous float64 arrays it owns and fills in place), indexed by
 * the enums below, which observation_native.py mirrors. */

#include <math.h>
#include <stdint.h>

#include "rails_native.c"

enum {
    C_DRONES, C_SIZE, C_OWN, C_SUBJECTS_START, C_SUBJECTS_SIZE, C_RAIL_START, C_CLOSEST,
    C_CONTOUR, C_PARAMS, C_FRAMING, C_OTHERS_START, C_AHEAD, C_CONFIG_SIZE
};
enum {
    B_OWN, B_ESTIMATES, B_THETAS, B_BETAS, B_PARAMS, B_FRAMING, B_AHEAD, B_RELATIVE,
    B_POINTS, B_TANGENTS, B_LOOKAHEAD, B_ROWS, B_POSITIONS, B_NEAR, B_WINDOWS, B_STALE,
    B_BUFFERS_SIZE
};
/* Per drone its rail: the addresses of the tables VirtualRail keeps for the C theta*
   (samples (n, 3), knots (n,), Newton coefficients (n - 1, 21)) and the sample count n, in
   `tables`; the knot spacing and length (m) in `scalars`. */
enum { T_SAMPLES, T_KNOTS, T_COEFFICIENTS, T_COUNT, T_SIZE };
enum { S_SPACING, S_LENGTH, S_SIZE };

/* Python's max(a, b) is b only if b > a, min(a, b) b only if b < a. */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* s(theta) (3) and, if tangent is not NULL, s'(theta) (3) of a rail, theta clamped to [0, L]. */
static void rail_point(const int64_t* table, const double* scalars, double theta, double* point,
                       double* tangent)
{
    const double* knots = (const double*)(intptr_t)table[T_KNOTS];
    const double* coefficients = (const double*)(intptr_t)table[T_COEFFICIENTS];
    int last_piece = (int)table[T_COUNT] - 2;
    double t = py_min(py_max(theta, 0.0), scalars[S_LENGTH]);
    int i = (int)(t / scalars[S_SPACING]);
    i = last_piece < i ? last_piece : i;
    double d = t - knots[i];
    const double* c = coefficients + 21 * i;
    for (int axis = 0; axis < 3; ++axis) {
        const double* a = c + 7 * axis;
        point[axis] = ((a[0] * d + a[1]) * d + a[2]) * d + a[3];
        if (tangent) tangent[axis] = (a[4] * d + a[5]) * d + a[2];
    }
}

/* theta* of every drone (VirtualRail.closest_theta with near and window_m): positions (n, 3),
   near (n,) -> thetas (n,). */
void cinema_team_closest_theta(const int64_t* config, double* const* buffers, const int64_t* tables,
                               const double* scalars, double window_m, double sample_spacing)
{
    const double* positions = buffers[B_POSITIONS];
    const double* near = buffers[B_NEAR];
    double* thetas = buffers[B_THETAS];
    for (int j = 0; j < config[C_DRONES]; ++j) {
        const int64_t* table = tables + T_SIZE * j;
        const double* scalar = scalars + S_SIZE * j;
        int count = (int)table[T_COUNT];
        double spacing = scalar[S_SPACING];
        int lo = (int)((near[j] - window_m) / spacing);
        int hi = (int)((near[j] + window_m) / spacing) + 2;
        lo = lo > 0 ? lo : 0;
        hi = hi < count ? hi : count;
        if (lo >= hi) {
            lo = 0;
            hi = count;
        }
        const double* p = positions + 3 * j;
        thetas[j] = cinema_closest_theta(
            (const double*)(intptr_t)table[T_SAMPLES], lo, hi, (const double*)(intptr_t)table[T_KNOTS],
            (const double*)(intptr_t)table[T_COEFFICIENTS], count - 1, spacing, scalar[S_LENGTH],
            sample_spacing, p[0], p[1], p[2]);
    }
}

/* Every drone's observation row at its theta* (observation_rows), as float32 into rows
   (n, size), and its rail frame (VirtualRail.frame with the look-aheads) into points (n, 3),
   tangents (n, 3) and lookahead (n, 3 ahead). relative (size,) holds for each entry the axis
   of the drone's position subtracted from it, or -1; the other drones' positions come from
   positions (n, 3), in drone order skipping the drone itself.
   windows (n,) holds the quantised theta (VirtualRail.solver_parameters' window key) at which
   each drone's params row was made: if a drone's key changed, the new key is written, the
   drone is flagged in stale (n,), and the function returns the number of stale drones without
   writing any row, for the caller to refresh their params and call again. */
int cinema_observation_rows(const int64_t* config, double* const* buffers, const int64_t* tables,
                            const double* scalars, double time_remaining_s,
                            double window_quantum_m)
{
    int n = (int)config[C_DRONES], size = (int)config[C_SIZE], own_size = (int)config[C_OWN];
    int n_ahead = (int)config[C_AHEAD];
    int params = (int)config[C_PARAMS], framing = (int)config[C_FRAMING];
    int subjects = (int)config[C_SUBJECTS_SIZE];
    const double* ahead = buffers[B_AHEAD];
    const double* relative = buffers[B_RELATIVE];
    const double* positions = buffers[B_POSITIONS];
    float* rows = (float*)buffers[B_ROWS];
    int stale = 0;
    for (int j = 0; j < n; ++j) {
        /* Python's round(x) rounds half to even, as rint does in the default rounding mode. */
        double key = rint(buffers[B_THETAS][j] / window_quantum_m) * window_quantum_m;
        if (!(key == buffers[B_WINDOWS][j])) {
            buffers[B_WINDOWS][j] = key;
            buffers[B_STALE][j] = 1.0;
            ++stale;
        }
    }
    if (stale) return stale;
    double row[size > 0 ? size : 1];
    for (int j = 0; j < n; ++j) {
        const int64_t* table = tables + T_SIZE * j;
        const double* scalar = scalars + S_SIZE * j;
        double theta = buffers[B_THETAS][j];
        double* point = buffers[B_POINTS] + 3 * j;
        double* tangent = buffers[B_TANGENTS] + 3 * j;
        double* lookahead = buffers[B_LOOKAHEAD] + 3 * n_ahead * j;
        rail_point(table, scalar, theta, point, tangent);
        for (int a = 0; a < n_ahead; ++a)
            rail_point(table, scalar, theta + ahead[a], lookahead + 3 * a, 0);
        for (int k = 0; k < own_size; ++k) row[k] = buffers[B_OWN][own_size * j + k];
        for (int k = 0; k < subjects; ++k) row[config[C_SUBJECTS_START] + k] = buffers[B_ESTIMATES][k];
        double* block = row + config[C_RAIL_START];
        *block++ = theta;
        *block++ = scalar[S_LENGTH];
        for (int k = 0; k < 3; ++k) *block++ = point[k];
        for (int k = 0; k < 3; ++k) *block++ = tangent[k];
        for (int k = 0; k < 3 * n_ahead; ++k) *block++ = lookahead[k];
        *block++ = buffers[B_BETAS][j];
        *block++ = time_remaining_s;
        *block++ = 0.0;
        for (int k = 0; k < params; ++k) *block++ = buffers[B_PARAMS][params * j + k];
        for (int k = 0; k < framing; ++k) *block++ = buffers[B_FRAMING][framing * j + k];
        double* other = row + config[C_OTHERS_START];
        for (int i = 0; i < n; ++i) {
            if (i == j) continue;
            for (int k = 0; k < 3; ++k) *other++ = positions[3 * i + k];
        }
        /* A zero position is subtracted as +0 (observation_rows adds 0.0 first). */
        double shift[3];
        for (int axis = 0; axis < 3; ++axis) shift[axis] = 0.0 + row[axis];
        for (int k = 0; k < size; ++k) {
            int axis = (int)relative[k];
            if (axis >= 0) row[k] -= shift[axis];
        }
        const double* closest = row + config[C_CLOSEST];
        row[config[C_CONTOUR]] = sqrt(
            (closest[0] * closest[0] + closest[2] * closest[2]) + closest[1] * closest[1]);
        for (int k = 0; k < size; ++k) rows[size * j + k] = (float)row[k];
    }
    return 0;
}
