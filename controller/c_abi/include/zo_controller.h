/* zo_controller.h: the controller contract of the Zero-One testbed (schedules/IPC.md) for
 * C and C++ programs. Link with -lzo_controller (target/release/libzo_controller.so, built by
 * `cargo build --release -p zo-controller-c`).
 *
 * A controller started by `zo replay --controller-cmd 'PROGRAM ARGS'` (or `zo live`) runs:
 *
 *     zo_link *link = zo_connect();               // reads ZO_SESSION etc. from the environment
 *     zo_observation o;
 *     for (;;) {
 *         int r = zo_next_observation(link, 0, &o); // 0: wait up to the run's silence limit
 *         if (r == ZO_STOP) break;                  // the run is over: exit 0
 *         if (r != ZO_OK) { fprintf(stderr, "%s\n", zo_last_error()); return 1; }
 *         compute(o.z, o.z_len, action);            // o.z is valid until the next call
 *         zo_send_action(link, action, act_width);
 *     }
 *     zo_close(link);
 *
 * Every action must answer the observation before it, be zo_act_width() wide and finite,
 * and should arrive before the next instant (o.next_due_ns): the plant measures how late it
 * is and, with faithful actuation, holds the previous action until it arrives.
 */
#ifndef ZO_CONTROLLER_H
#define ZO_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The contract version this header describes; zo_contract_version() is the library's. */
#define ZO_CONTRACT_VERSION 1

/* Return values of zo_next_observation and zo_send_action. */
#define ZO_OK 0
#define ZO_STOP 1
#define ZO_TIMEOUT 2
#define ZO_ERROR (-1)

typedef struct ZoLink zo_link;

/* One (perturbed, normalized) observation. z points into shared memory and stays valid
 * until the next zo_send_action or zo_next_observation on the same link. Times are
 * CLOCK_MONOTONIC nanoseconds (zo_monotonic_ns). */
typedef struct {
    uint64_t seq;          /* the instant; the action answering it carries it back */
    const double *z;       /* z_len entries */
    uint32_t z_len;
    uint64_t release_ns;   /* when the adversary released it */
    uint64_t next_due_ns;  /* when the next observation is due (0: unknown, at once) */
    uint64_t arrived_ns;   /* when this process received it */
} zo_observation;

uint32_t zo_contract_version(void);
uint64_t zo_monotonic_ns(void);
/* What the last failing call on this thread said. It is not cleared by a call that succeeds,
 * and the pointer is valid until the next failing call on the same thread. */
const char *zo_last_error(void);

/* Connects to the run in this process's environment (use the link from the thread that
 * connected: that thread is the one tuned) (ZO_SESSION, ZO_CONTRACT_VERSION,
 * ZO_OBS_WIDTH, ZO_ACT_WIDTH, ZO_WAIT, ZO_POLL_WINDOW_US, ZO_TIMEOUT_S; ZO_CPU optional) and
 * says hello to the plant. Tunes the calling thread as the built-in controller does (timer
 * slack 1 ns, SCHED_FIFO 50 where permitted, pinned to ZO_CPU). NULL on error, for instance
 * when zo speaks another contract version. */
zo_link *zo_connect(void);
int zo_obs_width(const zo_link *link);
int zo_act_width(const zo_link *link);
/* Waits until deadline_ns (0: the silence limit from now), sleeping until the observation is
 * due and then polling as ZO_WAIT says. ZO_OK, ZO_STOP, ZO_TIMEOUT or ZO_ERROR. */
int zo_next_observation(zo_link *link, uint64_t deadline_ns, zo_observation *out);
/* Sends the action answering the last observation: len == zo_act_width(link). */
int zo_send_action(zo_link *link, const double *action, size_t len);
void zo_close(zo_link *link);

#ifdef __cplusplus
}
#endif

#endif
