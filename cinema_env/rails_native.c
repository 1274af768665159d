/* theta* (closest rail point, eq. 4) for cinema_env.rails.VirtualRail.closest_theta.
 *
 * The same operations in the same order as the Python code (dense search over the window's
 * samples for the first smallest squared distance, then at most 8 clamped Newton steps on
 * (s - p) . s' = 0 on the piecewise cubic), compiled without contraction into fused
 * multiply-adds, so it returns the same double.
 *
 * Then the step kernel's team-wide rail step (cinema_rail_advance, cinema_rail_frames). Their
 * tables (config entries C_*, buffer addresses B_*, per rail T_* and S_*, constants K_*) come
 * from rails_native.py, which writes them into rails_native_tables.h. */

#include <math.h>
#include <stdint.h>

#include "rails_native_tables.h"

double cinema_closest_theta(
    const double* samples, int lo_index, int hi_index, const double* knots,
    const double* coefficients, int n_pieces, double knot_spacing, double length,
    double sample_spacing, double px, double py, double pz)
{
    int nearest = lo_index;
    double best = 0.0;
    for (int i = lo_index; i < hi_index; ++i) {
        double dx = samples[3 * i] - px, dy = samples[3 * i + 1] - py;
        double dz = samples[3 * i + 2] - pz;
        double squared = dx * dx + dy * dy + dz * dz;
        if (i == lo_index || squared < best) {
            best = squared;
            nearest = i;
        }
    }
    double theta = knots[nearest];
    double lo = theta - 2 * sample_spacing, hi = theta + 2 * sample_spacing;
    /* Python's max(a, b) is b only if b > a, min(a, b) b only if b < a (this keeps the sign
       of a zero as Python does). */
    lo = 0.0 > lo ? 0.0 : lo;
    hi = length < hi ? length : hi;
    for (int iteration = 0; iteration < 8; ++iteration) {
        int i = (int)(theta / knot_spacing);
        i = n_pieces - 1 < i ? n_pieces - 1 : i;
        double d = theta - knots[i];
        const double* c = coefficients + 21 * i;
        double rx = ((c[0] * d + c[1]) * d + c[2]) * d + c[3] - px;
        double ry = ((c[7] * d + c[8]) * d + c[9]) * d + c[10] - py;
        double rz = ((c[14] * d + c[15]) * d + c[16]) * d + c[17] - pz;
        double tx = (c[4] * d + c[5]) * d + c[2];
        double ty = (c[11] * d + c[12]) * d + c[9];
        double tz = (c[18] * d + c[19]) * d + c[16];
        double grad = rx * tx + ry * ty + rz * tz;
        double hess = tx * tx + ty * ty + tz * tz
            + rx * (c[6] * d + c[5]) + ry * (c[13] * d + c[12]) + rz * (c[20] * d + c[19]);
        if (hess <= 1e-9) break;
        double step = grad / hess;
        double clamped = theta - step;
        clamped = lo > clamped ? lo : clamped;
        clamped = hi < clamped ? hi : clamped;
        if ((step < 0 ? -step : step) < 1e-9 || clamped == theta) return clamped;
        theta = clamped;
    }
    return theta;
}

#define BUFFER(name) (buffers[B_##name])

/* s(theta) (3) and, if tangent is not NULL, s'(theta) (3) of a rail, theta clamped to [0, L]
   (VirtualRail._piece). */
static void rail_point(const int64_t* table, const double* scalar, double theta, double* point,
                       double* tangent)
{
    const double* knots = (const double*)(intptr_t)table[T_KNOTS];
    const double* coefficients = (const double*)(intptr_t)table[T_COEFFICIENTS];
    int last_piece = (int)table[T_COUNT] - 2;
    double t = 0.0 > theta ? 0.0 : theta;
    t = scalar[S_LENGTH] < t ? scalar[S_LENGTH] : t;
    int i = (int)(t / scalar[S_SPACING]);
    i = last_piece < i ? last_piece : i;
    double d = t - knots[i];
    for (int axis = 0; axis < 3; ++axis) {
        const double* a = coefficients + 21 * i + 7 * axis;
        point[axis] = ((a[0] * d + a[1]) * d + a[2]) * d + a[3];
        if (tangent) tangent[axis] = (a[4] * d + a[5]) * d + a[2];
    }
}

/* Every drone's theta* searched within K_WINDOW of its previous one (VirtualRail.closest_theta
   with `near`), its rate over B_DT_POWERS[0] seconds (0 for a zero step) and whether its
   position left the flight volume B_VOLUME (min corner, max corner): 1, else 0. */
void cinema_rail_advance(const int64_t* config, double* const* buffers, const int64_t* tables,
                         const double* scalars)
{
    double dt = BUFFER(DT_POWERS)[0], window = BUFFER(CONSTANTS)[K_WINDOW];
    const double* volume = BUFFER(VOLUME);
    for (int j = 0; j < config[C_DRONES]; ++j) {
        const int64_t* table = tables + T_SIZE * j;
        const double* scalar = scalars + S_SIZE * j;
        const double* p = BUFFER(STATES) + config[C_STATE] * j;
        double near = BUFFER(THETAS)[j], spacing = scalar[S_SPACING];
        int count = (int)table[T_COUNT];
        int lo = (int)((near - window) / spacing), hi = (int)((near + window) / spacing) + 2;
        lo = lo > 0 ? lo : 0;
        hi = hi < count ? hi : count;
        if (lo >= hi) {
            lo = 0;
            hi = count;
        }
        double theta = cinema_closest_theta(
            (const double*)(intptr_t)table[T_SAMPLES], lo, hi,
            (const double*)(intptr_t)table[T_KNOTS],
            (const double*)(intptr_t)table[T_COEFFICIENTS], count - 1, spacing,
            scalar[S_LENGTH], BUFFER(CONSTANTS)[K_SAMPLE_SPACING], p[0], p[1], p[2]);
        BUFFER(THETAS)[j] = theta;
        BUFFER(THETA_DOTS)[j] = dt > 0 ? (theta - near) / dt : 0.0;
        int inside = 1;
        for (int c = 0; c < 3; ++c) inside = inside && volume[c] <= p[c] && p[c] <= volume[3 + c];
        BUFFER(LEFT_VOLUME)[j] = inside ? 0.0 : 1.0;
    }
}

/* Every drone's rail frame at theta* (VirtualRail.frame with the look-aheads B_AHEAD) into
   B_POINTS, B_TANGENTS (n x 3) and B_LOOKAHEAD (n x 3 ahead); where a drone's quantised
   theta* (VirtualRail.solver_parameters' window key, Python's round: half to even, as rint)
   differs from B_WINDOWS, the key is written there and the drone flagged in B_STALE. Returns
   the number of stale drones, whose rail parameters the caller refits. */
int cinema_rail_frames(const int64_t* config, double* const* buffers, const int64_t* tables,
                       const double* scalars)
{
    int stale = 0, ahead = (int)config[C_AHEAD];
    double quantum = BUFFER(CONSTANTS)[K_QUANTUM];
    for (int j = 0; j < config[C_DRONES]; ++j) {
        const int64_t* table = tables + T_SIZE * j;
        const double* scalar = scalars + S_SIZE * j;
        double theta = BUFFER(THETAS)[j];
        rail_point(table, scalar, theta, BUFFER(POINTS) + 3 * j, BUFFER(TANGENTS) + 3 * j);
        for (int a = 0; a < ahead; ++a) {
            rail_point(table, scalar, theta + BUFFER(AHEAD)[a],
                       BUFFER(LOOKAHEAD) + 3 * (ahead * j + a), 0);
        }
        double key = rint(theta / quantum) * quantum;
        if (!(key == BUFFER(WINDOWS)[j])) {
            BUFFER(WINDOWS)[j] = key;
            BUFFER(STALE)[j] = 1.0;
            ++stale;
        }
    }
    return stale;
}

/* A control step's rail work in one call: cinema_rail_advance, then cinema_rail_frames
   (returning what it returns). */
int cinema_rail_step(const int64_t* config, double* const* buffers, const int64_t* tables,
                     const double* scalars)
{
    cinema_rail_advance(config, buffers, tables, scalars);
    return cinema_rail_frames(config, buffers, tables, scalars);
}
