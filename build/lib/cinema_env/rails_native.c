/* theta* (closest rail point, eq. 4) for cinema_env.rails.VirtualRail.closest_theta.
 *
 * The same operations in the same order as the Python code (dense search over the window's
 * samples for the first smallest squared distance, then at most 8 clamped Newton steps on
 * (s - p) . s' = 0 on the piecewise cubic), compiled without contraction into fused
 * multiply-adds, so it returns the same double. */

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
