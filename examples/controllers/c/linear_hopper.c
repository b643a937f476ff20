/* A controller in C for the Zero-One testbed: a hand-written linear policy on Hopper
 * (a PD law on the three joints, in the normalized observation z the adversary releases),
 * through libzo_controller's C ABI (controller/c_abi/include/zo_controller.h).
 *
 *     bash examples/controllers/c/build.sh        # → target/release/linear_hopper
 *     zo replay --schedule hopper.json --policy builtin \
 *         --controller-cmd target/release/linear_hopper
 *
 * Hopper-v4's observation is qpos[1:] (height, torso pitch, thigh, leg, foot angles) then
 * qvel (6 entries): the torso's pitch is z[1] and its rate z[7]. With
 * --work-us N the controller spends N µs of CPU before each action (a slow controller,
 * to see deadline misses and actuation error rather than a hang).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "zo_controller.h"

static double clip(double v) { return v < -1.0 ? -1.0 : (v > 1.0 ? 1.0 : v); }

int main(int argc, char **argv) {
    double work_us = 0.0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--work-us") == 0 && i + 1 < argc) {
            work_us = atof(argv[++i]);
        } else {
            fprintf(stderr, "usage: %s [--work-us N]\n", argv[0]);
            return 2;
        }
    }
    zo_link *link = zo_connect();
    if (!link) {
        fprintf(stderr, "linear_hopper: error: %s\n", zo_last_error());
        return 1;
    }
    if (zo_obs_width(link) != 11 || zo_act_width(link) != 3) {
        fprintf(stderr, "linear_hopper: error: this policy is for Hopper (11 observations, 3 actions), not %d and %d\n",
                zo_obs_width(link), zo_act_width(link));
        zo_close(link);
        return 1;
    }
    const double k_pitch = -0.5, k_rate = -0.1;
    zo_observation o;
    int status = 0;
    for (;;) {
        int r = zo_next_observation(link, 0, &o);
        if (r == ZO_STOP) break;
        if (r != ZO_OK) {
            fprintf(stderr, "linear_hopper: error: %s\n", r == ZO_TIMEOUT ? "the run fell silent" : zo_last_error());
            status = 1;
            break;
        }
        double action[3];
        action[0] = clip(k_pitch * o.z[1] + k_rate * o.z[7]); /* thigh */
        action[1] = clip(k_pitch * o.z[1]);                    /* leg */
        action[2] = clip(k_pitch * o.z[1]);                    /* foot */
        if (work_us > 0) {
            uint64_t until = zo_monotonic_ns() + (uint64_t)(work_us * 1e3);
            while (zo_monotonic_ns() < until) {
            }
        }
        if (zo_send_action(link, action, 3) != ZO_OK) {
            fprintf(stderr, "linear_hopper: error: %s\n", zo_last_error());
            status = 1;
            break;
        }
    }
    zo_close(link);
    return status;
}
