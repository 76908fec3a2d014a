/* hylos_client: an external controller's side of the hylos-sim protocol (docs/protocol.md).
 *
 * C99, POSIX sockets, no other library. One connection per hylos_client:
 *
 *     hylos_client c;
 *     if (hylos_connect(&c, NULL, "my-controller") != 0) { fprintf(stderr, "%s\n", c.error); return 1; }
 *     while (hylos_next(&c) == 1) {               // 1: a measurement for tick c.tick; 0: BYE; -1: error
 *         const double *alpha = hylos_field(&c, "alpha");   // (4,) rad, NULL if absent
 *         double targets[16];                     // per leg fl, fr, rl, rr: alpha_dot, beta_dot, gamma_dot, omega
 *         ...
 *         if (hylos_send_targets(&c, targets) != 0) break;
 *     }
 *     hylos_close(&c);
 *
 * hylos_connect(&c, NULL, ...) connects to $HYLOS_SIM_CONTROLLER, set by the simulator that started
 * the program; an address is "unix:PATH" or "tcp:HOST:PORT". */
#ifndef HYLOS_CLIENT_H
#define HYLOS_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#define HYLOS_PROTOCOL_VERSION 1
#define HYLOS_MAX_NDIM 4

enum { HYLOS_HELLO = 1, HYLOS_READY = 2, HYLOS_MEASUREMENT = 3, HYLOS_TARGETS = 4, HYLOS_BYE = 5, HYLOS_ERROR = 6 };

typedef struct {
    char name[65];                 /* ASCII, NUL-terminated */
    uint32_t ndim;                 /* 0 (a number) .. HYLOS_MAX_NDIM */
    uint32_t dims[HYLOS_MAX_NDIM];
    size_t count;                  /* the product of dims (1 for ndim 0) */
    double *data;                  /* count values in C order */
} hylos_array;

typedef struct {
    int fd;
    double dt;                     /* s: the control period */
    char *context_json;            /* the HELLO's JSON text (options, sensors), NUL-terminated */
    hylos_array *params;           /* the robot's parameters */
    uint32_t n_params;
    hylos_array *path;             /* the reference path: t, x, y, theta, vx, vy, wz */
    uint32_t n_path;
    hylos_array *fields;           /* the measurement's layout; data points into values */
    uint32_t n_fields;
    size_t n_values;
    double *values;                /* the current measurement: n_values f64 */
    uint32_t tick;                 /* the current measurement's tick */
    char error[256];               /* why the last call failed */
} hylos_client;

/* Connect (address NULL: $HYLOS_SIM_CONTROLLER), read the HELLO, answer READY with name. 0 or -1. */
int hylos_connect(hylos_client *c, const char *address, const char *name);
/* Wait for the next frame: 1 a MEASUREMENT (c->values, c->tick), 0 BYE, -1 an error (c->error). */
int hylos_next(hylos_client *c);
/* The tick's 16 targets, row-major (4, 4), rad/s. 0 or -1. */
int hylos_send_targets(hylos_client *c, const double targets[16]);
/* The same with n scalar diagnostics (names [A-Za-z_][A-Za-z0-9_]*, logged under /controller/<name>). */
int hylos_send_targets_diag(hylos_client *c, const double targets[16], size_t n, const char *const *names,
                            const double *values);
/* Tell the simulator why this controller stops (the run stops with that message). 0 or -1. */
int hylos_send_error(hylos_client *c, const char *message);
/* A measurement field (current tick) or a parameter by name; NULL if there is none. */
const double *hylos_field(const hylos_client *c, const char *name);
const hylos_array *hylos_param(const hylos_client *c, const char *name);
/* The reference at time t: pose (x_d, y_d, theta_d) m, m, rad and its rate, as the simulator samples it. */
int hylos_path_sample(const hylos_client *c, double t, double pose[3], double rate[3]);
void hylos_close(hylos_client *c);

#endif
