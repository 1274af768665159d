/* The env's per-step arithmetic after the physics, for cinema_env.step_kernel.NativeStepKernel:
 * the subjects' Kalman filters, every drone's theta*, its rate and the flight-volume test, and
 * every drone's observation row and rail frame.
 *
 * The same operations in the same order as the Python code they replace
 * (ConstantVelocityKalmanFilter, VirtualRail.closest_theta's window and VirtualRail.frame,
 * cinema_env.observation.observation_rows, PythonStepKernel), compiled without contraction
 * into fused multiply-adds, so they give the same numbers.
 *
 * Arguments come as tables written once by the Python side: `config` (integers), `buffers`
 * (addresses of contiguous float64 arrays it owns and fills in place) and the rails' `tables`
 * and `scalars`, indexed by the enums below, which step_kernel.py mirrors. */

#include <math.h>
#include <stdint.h>

#include "rails_native.c"

#ifdef CINEMA_NUMPY_RANDOM
/* numpy's own standard normal sampler (numpy/random/distributions.h, linked from the
   libnpyrandom.a numpy ships): the numbers Generator.standard_normal gives, drawn from the
   Generator's bit generator (its bitgen_t). */
void random_standard_normal_fill(void* bitgen_state, intptr_t count, double* out);
#endif

enum {
    C_DRONES, C_SUBJECTS, C_SIZE, C_SUBJECTS_START, C_RAIL_START, C_CLOSEST, C_CONTOUR,
    C_PARAMS, C_FRAMING, C_OTHERS_START, C_AHEAD, C_NOISY, C_DRAWS, C_NOISE_SOURCE, C_CONFIG_SIZE
};
enum {
    B_STATES, B_VELOCITIES, B_MEASUREMENTS, B_FRESH, B_FILTER_STATES, B_FILTER_COVARIANCES,
    B_DRAWS, B_SUBJECT_DRAWS, B_NOISE, B_THETAS, B_THETA_DOTS, B_LEFT, B_VOLUME, B_CONSTANTS,
    B_STEP, B_BETAS, B_PARAMS, B_FRAMING, B_AHEAD, B_RELATIVE, B_POINTS, B_TANGENTS, B_LOOKAHEAD, B_ROWS,
    B_WINDOWS, B_STALE, B_BUFFERS_SIZE
};
/* B_CONSTANTS: the filters' q = sigma_a^2, r = sigma_m^2 and initial velocity variance; the
   theta* search window and sample spacing (m); the solver-window quantum (m); the std (m) of
   the simulated noise added to the measurements (0: none). B_STEP: the time step dt (s) of the
   next advance and dt^2, dt^3, dt^4 as Python's ** gives them. */
enum { K_Q, K_R, K_V0, K_WINDOW, K_SPACING, K_QUANTUM, K_SUBJECT_NOISE, K_CONSTANTS_SIZE };
enum { D_DT, D_DT2, D_DT3, D_DT4, D_STEP_SIZE };
/* Per drone its rail: the addresses of the tables VirtualRail keeps for the C theta*
   (samples (n, 3), knots (n,), Newton coefficients (n - 1, 21)) and the sample count n, in
   `tables`; the knot spacing and length (m) in `scalars`. */
enum { T_SAMPLES, T_KNOTS, T_COEFFICIENTS, T_COUNT, T_SIZE };
enum { S_SPACING, S_LENGTH, S_SIZE };
enum { STATE = 10, OWN = 11 };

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

/* Subject s's measurement (3): its row of B_MEASUREMENTS plus the simulated noise, std times
   its standard normal draws as numpy's Generator.normal(0, std) makes it (0 + std z). */
static void measured(double* const* buffers, int s, double* z)
{
    const double* m = buffers[B_MEASUREMENTS] + 3 * s;
    double std = buffers[B_CONSTANTS][K_SUBJECT_NOISE];
    for (int c = 0; c < 3; ++c) {
        z[c] = std > 0.0 ? m[c] + (0.0 + std * buffers[B_SUBJECT_DRAWS][3 * s + c]) : m[c];
    }
}

/* The filters' first update: position = measurement, velocity 0, covariance diag(r, v0). */
void cinema_reset_filters(const int64_t* config, double* const* buffers)
{
    const double* k = buffers[B_CONSTANTS];
    for (int s = 0; s < config[C_SUBJECTS]; ++s) {
        double* x = buffers[B_FILTER_STATES] + 6 * s;
        double* p = buffers[B_FILTER_COVARIANCES] + 3 * s;
        double z[3];
        measured(buffers, s, z);
        for (int c = 0; c < 3; ++c) {
            x[c] = z[c];
            x[3 + c] = 0.0;
        }
        p[0] = k[K_R];
        p[1] = 0.0;
        p[2] = k[K_V0];
    }
}

/* One step of dt after the physics: every filter's predict(dt) and, where its measurement is
   fresh (1), update(measurement); every drone's theta* near its previous one, its rate (m/s;
   0 for dt = 0) and whether it left the flight volume (1) or not (0). */
void cinema_advance(const int64_t* config, double* const* buffers, const int64_t* tables,
                    const double* scalars)
{
    const double* k = buffers[B_CONSTANTS];
    const double* step = buffers[B_STEP];
    double dt = step[D_DT], q = k[K_Q], r = k[K_R];
    for (int s = 0; s < config[C_SUBJECTS]; ++s) {
        double* x = buffers[B_FILTER_STATES] + 6 * s;
        double* p = buffers[B_FILTER_COVARIANCES] + 3 * s;
        for (int c = 0; c < 3; ++c) x[c] = x[c] + dt * x[3 + c];
        double pp = p[0], pv = p[1], vv = p[2];
        pp = pp + 2 * dt * pv + dt * dt * vv + q * step[D_DT4] / 4;
        pv = pv + dt * vv + q * step[D_DT3] / 2;
        vv = vv + q * step[D_DT2];
        if (buffers[B_FRESH][s] == 0.0) {
            p[0] = pp;
            p[1] = pv;
            p[2] = vv;
            continue;
        }
        double z[3];
        measured(buffers, s, z);
        double sum = pp + r;
        double k_p = pp / sum, k_v = pv / sum;
        for (int c = 0; c < 3; ++c) {
            double innovation = z[c] - x[c];
            x[c] = x[c] + k_p * innovation;
            x[3 + c] = x[3 + c] + k_v * innovation;
        }
        double a = 1.0 - k_p;
        p[0] = a * a * pp + k_p * k_p * r;
        p[1] = a * (pv - k_v * pp) + k_p * k_v * r;
        p[2] = vv - 2 * k_v * pv + k_v * k_v * pp + k_v * k_v * r;
    }
    const double* volume = buffers[B_VOLUME];
    double window = k[K_WINDOW];
    for (int j = 0; j < config[C_DRONES]; ++j) {
        const int64_t* table = tables + T_SIZE * j;
        const double* scalar = scalars + S_SIZE * j;
        const double* position = buffers[B_STATES] + STATE * j;
        double near = buffers[B_THETAS][j];
        int count = (int)table[T_COUNT];
        double spacing = scalar[S_SPACING];
        int lo = (int)((near - window) / spacing);
        int hi = (int)((near + window) / spacing) + 2;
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
            scalar[S_LENGTH], k[K_SPACING], position[0], position[1], position[2]);
        buffers[B_THETAS][j] = theta;
        buffers[B_THETA_DOTS][j] = dt > 0 ? (theta - near) / dt : 0.0;
        int inside = 1;
        for (int c = 0; c < 3; ++c) {
            inside = inside && volume[c] <= position[c] && position[c] <= volume[3 + c];
        }
        buffers[B_LEFT][j] = inside ? 0.0 : 1.0;
    }
}

/* Every drone's observation row at its theta* (observation_rows) as float32 into rows
   (n, size), its rail frame (VirtualRail.frame with the look-aheads) into points (n, 3),
   tangents (n, 3) and lookahead (n, 3 ahead). The own fields are the states and velocities
   plus, per noisy field (noise: field, std), std times the drone's draw (draws: n x noisy x 3).
   relative (size,) holds for each entry the axis of the drone's position subtracted from it,
   or -1; the other drones' positions are their true ones, in drone order skipping the drone.
   windows (n,) holds the quantised theta* (VirtualRail.solver_parameters' window key) at which
   each drone's params row was fitted: if a drone's key changed, the new key is written, the
   drone is flagged in stale (n,), and the function returns the number of stale drones without
   writing any row, for the caller to refit their params and call again. */
int cinema_rows(const int64_t* config, double* const* buffers, const int64_t* tables,
                const double* scalars, double time_remaining_s)
{
    int n = (int)config[C_DRONES], size = (int)config[C_SIZE];
    int n_ahead = (int)config[C_AHEAD], noisy = (int)config[C_NOISY];
    int params = (int)config[C_PARAMS], framing = (int)config[C_FRAMING];
    int subjects = 6 * (int)config[C_SUBJECTS];
    double quantum = buffers[B_CONSTANTS][K_QUANTUM];
    const double* states = buffers[B_STATES];
    const double* ahead = buffers[B_AHEAD];
    const double* relative = buffers[B_RELATIVE];
    float* rows = (float*)buffers[B_ROWS];
    int stale = 0;
    for (int j = 0; j < n; ++j) {
        /* Python's round(x) rounds half to even, as rint does in the default rounding mode. */
        double key = rint(buffers[B_THETAS][j] / quantum) * quantum;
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
        const double* x = states + STATE * j;
        double theta = buffers[B_THETAS][j];
        double* point = buffers[B_POINTS] + 3 * j;
        double* tangent = buffers[B_TANGENTS] + 3 * j;
        double* lookahead = buffers[B_LOOKAHEAD] + 3 * n_ahead * j;
        rail_point(table, scalar, theta, point, tangent);
        for (int a = 0; a < n_ahead; ++a)
            rail_point(table, scalar, theta + ahead[a], lookahead + 3 * a, 0);
        /* position, velocity, attitude, gimbal */
        for (int c = 0; c < 3; ++c) {
            row[c] = x[c];
            row[3 + c] = buffers[B_VELOCITIES][3 * j + c];
            row[6 + c] = x[5 + c];
        }
        row[9] = x[8];
        row[10] = x[9];
        for (int f = 0; f < noisy; ++f) {
            int field = (int)buffers[B_NOISE][2 * f];
            double std = buffers[B_NOISE][2 * f + 1];
            const double* draw = buffers[B_DRAWS] + 3 * (noisy * j + f);
            for (int c = 0; c < 3; ++c) row[3 * field + c] = row[3 * field + c] + std * draw[c];
        }
        for (int k = 0; k < subjects; ++k)
            row[config[C_SUBJECTS_START] + k] = buffers[B_FILTER_STATES][k];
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
            for (int k = 0; k < 3; ++k) *other++ = states[STATE * i + k];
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

/* 1 where this build draws the step's noise itself (numpy's sampler linked in), else 0. */
int cinema_draws_noise(void)
{
#ifdef CINEMA_NUMPY_RANDOM
    return 1;
#else
    return 0;
#endif
}

/* A control step in one call: where config[C_NOISE_SOURCE] holds the address of a numpy bit
   generator (and this build draws noise), its C_DRAWS standard normal draws into the step's
   draws (which B_SUBJECT_DRAWS starts: the subjects', then the own-state ones); then
   cinema_advance, then cinema_rows (returning what it returns). */
int cinema_step(const int64_t* config, double* const* buffers, const int64_t* tables,
                const double* scalars, double time_remaining_s)
{
#ifdef CINEMA_NUMPY_RANDOM
    if (config[C_NOISE_SOURCE] != 0 && config[C_DRAWS] > 0) {
        random_standard_normal_fill((void*)(intptr_t)config[C_NOISE_SOURCE], config[C_DRAWS],
                                    buffers[B_SUBJECT_DRAWS]);
    }
#endif
    cinema_advance(config, buffers, tables, scalars);
    return cinema_rows(config, buffers, tables, scalars, time_remaining_s);
}

/* Scripted walkers (WaypointWalker.position and velocity): walker i's phase table
   (WaypointWalker.phase_table) at address tables[i], its time (s) times[i]; its position (m)
   and velocity (m/s) are written to row rows[i] of positions and velocities (K x 3). */
void cinema_walkers(int64_t n, const int64_t* tables, const double* times, const int64_t* rows,
                    double* positions, double* velocities)
{
    for (int i = 0; i < n; ++i) {
        const double* table = (const double*)(intptr_t)tables[i];
        int count = (int)table[0];
        double start = table[2], period = table[3];
        const double* phases = table + 7;
        double t = times[i];
        if (table[1] != 0.0 && t >= start + period) t = start + fmod(t - start, period);
        /* bisect_right over the phase start times, minus one */
        int lo = 0, hi = count;
        while (lo < hi) {
            int mid = (lo + hi) / 2;
            if (t < phases[9 * mid]) hi = mid; else lo = mid + 1;
        }
        int index = lo - 1;
        double* p = positions + 3 * rows[i];
        double* v = velocities + 3 * rows[i];
        if (index < 0) {
            /* before the first phase: at rest on the first waypoint */
            for (int c = 0; c < 3; ++c) {
                p[c] = table[4 + c] + 0.0 * 0.0;
                v[c] = 0.0 * 0.0;
            }
            continue;
        }
        const double* phase = phases + 9 * index;
        double tau = t - phase[0];
        double v0 = phase[7], a = phase[8];
        double distance = v0 * tau + 0.5 * a * tau * tau;
        double speed = v0 + a * tau;
        for (int c = 0; c < 3; ++c) {
            p[c] = phase[1 + c] + distance * phase[4 + c];
            v[c] = speed * phase[4 + c];
        }
    }
}

/* The team's normalised actions (n x 6, raw) clipped to [-1, 1] into `clipped` and scaled by
   `scale` (6, the model's input scale) into the physical inputs `inputs` (n x 6), as
   np.minimum(np.maximum(raw, -1), 1) * scale; returns 0, writing nothing, where any raw
   entry is not finite. */
int cinema_actions(int64_t n, const double* raw, const double* scale, double* clipped,
                   double* inputs)
{
    for (int64_t i = 0; i < 6 * n; ++i) {
        if (!isfinite(raw[i])) return 0;
    }
    for (int64_t i = 0; i < 6 * n; ++i) {
        double a = raw[i];
        double c = a < -1.0 ? -1.0 : a;
        c = c > 1.0 ? 1.0 : c;
        clipped[i] = c;
        inputs[i] = c * scale[i % 6];
    }
    return 1;
}
