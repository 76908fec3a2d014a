/* An example external controller in C (docs/protocol.md): the paper's trajectory control (eq.
 * 21-23) on the wheels and the steering, the legs held at their home angles (no posture control).
 * It drives flat_line and passes its bounds:
 *
 *     cc -std=c99 -O2 -o flat_line_controller flat_line_controller.c hylos_client.c -lm
 *     hylos-sim run flat_line --check --set 'controller.external="./flat_line_controller"'
 *
 * Per tick: the reference u_d(t) and its rate from the path the HELLO carries; the velocity the
 * platform must have, v = R(theta)^T (u_d_dot + Kt (u_d - u)) and theta_dot; each wheel's contact
 * velocity from it; the wheel steered along it (a servo on gamma) and spun at its speed / radius. */
#include <math.h>
#include <stdio.h>

#include "hylos_client.h"

#define KT 1.0          /* 1/s: trajectory gain (eq. 23) */
#define STEER_GAIN 5.0  /* 1/s: steering servo toward the wheel's direction */
#define HOLD_GAIN 5.0   /* 1/s: the legs' servo toward their home angles */
#define MIN_SPEED 0.02  /* m/s: below this contact speed the steering is held */
#define PI 3.14159265358979323846

static double wrap(double a) { return atan2(sin(a), cos(a)); }
static double clamp(double v, double lim) { return v > lim ? lim : v < -lim ? -lim : v; }

static int step(hylos_client *c, double gamma_target[4], double out[16]) {
    const double *alpha = hylos_field(c, "alpha"), *beta = hylos_field(c, "beta"), *gamma = hylos_field(c, "gamma");
    const double *t = hylos_field(c, "time"), *x = hylos_field(c, "x"), *y = hylos_field(c, "y");
    const double *theta = hylos_field(c, "theta");
    const hylos_array *hip = hylos_param(c, "hip"), *knee = hylos_param(c, "knee_offset");
    const hylos_array *wheel = hylos_param(c, "wheel_offset"), *rw = hylos_param(c, "rw");
    const hylos_array *home = hylos_param(c, "home"), *limit = hylos_param(c, "speed_limit");
    double pose[3], rate[3], ex, ey, co, si, vx, vy, w;
    int i;
    if (!alpha || !beta || !gamma || !t || !x || !y || !theta || !hip || !knee || !wheel || !rw || !home || !limit)
        return -1;
    if (hylos_path_sample(c, *t, pose, rate) != 0) return -1;
    co = cos(*theta); si = sin(*theta);
    ex = rate[0] + KT * (pose[0] - *x);           /* world-frame velocity asked of G */
    ey = rate[1] + KT * (pose[1] - *y);
    vx = co * ex + si * ey;                         /* in the platform frame */
    vy = -si * ex + co * ey;
    w = rate[2] + KT * wrap(pose[2] - *theta);
    for (i = 0; i < 4; i++) {
        const double *lim = limit->data + 4 * i;
        /* the wheel centre in the platform frame (planar legs: eq. 16 in x) */
        double l1 = hypot(knee->data[3 * i], knee->data[3 * i + 2]), l2 = hypot(wheel->data[3 * i], wheel->data[3 * i + 2]);
        double side = knee->data[3 * i] >= 0 ? 1.0 : -1.0;
        double px = hip->data[3 * i] + side * (l1 * cos(alpha[i]) + l2 * cos(alpha[i] + beta[i]));
        double py = hip->data[3 * i + 1];
        double cx = vx - w * py, cy = vy + w * px; /* the contact's velocity */
        double speed = hypot(cx, cy), spin;
        if (speed > MIN_SPEED) {
            double g = atan2(cy, cx);
            if (g > PI / 2) g -= PI;               /* roll backwards rather than steer past 90 deg */
            if (g < -PI / 2) g += PI;
            gamma_target[i] = g;
        }
        spin = (cx * cos(gamma[i]) + cy * sin(gamma[i])) / rw->data[i];
        out[4 * i + 0] = clamp(HOLD_GAIN * (home->data[2 * i] - alpha[i]), lim[0]);
        out[4 * i + 1] = clamp(HOLD_GAIN * (home->data[2 * i + 1] - beta[i]), lim[1]);
        out[4 * i + 2] = clamp(STEER_GAIN * wrap(gamma_target[i] - gamma[i]), lim[2]);
        out[4 * i + 3] = clamp(spin, lim[3]);
    }
    return 0;
}

int main(void) {
    hylos_client c;
    double gamma_target[4] = {0, 0, 0, 0}, targets[16];
    int got, first = 1;
    if (hylos_connect(&c, NULL, "c example: flat_line_controller") != 0) {
        fprintf(stderr, "flat_line_controller: %s\n", c.error);
        return 1;
    }
    while ((got = hylos_next(&c)) == 1) {
        if (first) {
            const double *g = hylos_field(&c, "gamma");
            int i;
            for (i = 0; g && i < 4; i++) gamma_target[i] = g[i];
            first = 0;
        }
        if (step(&c, gamma_target, targets) != 0) {
            hylos_send_error(&c, "flat_line_controller: a field or parameter it needs is missing");
            break;
        }
        if (hylos_send_targets(&c, targets) != 0) break;
    }
    if (got < 0) fprintf(stderr, "flat_line_controller: %s\n", c.error);
    hylos_close(&c);
    return got < 0 ? 1 : 0;
}
