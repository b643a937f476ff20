/* zo_controller.h: the controller contract of the Zero-One testbed (schedules/IPC.md) for
 * C and C++ programs. Link with -lzo_controller (target/release/libzo_controller.so, built by
 * `cargo build --release -p zo-controller-c`).
 *
 * A controller started by `zo replay --controller-cmd 'PROGRAM ARGS'` (or `zo live`) runs:
 *
 *     load_policy();                              // set-up first: zo_connect starts the clock
 *     zo_link *link = zo_connect();               // reads ZO_SESSION etc. from the environment
 *     if (!link) { fprintf(stderr, "ctl: error: %s\n", zo_last_error()); return 1; }
 *     zo_observation o;
 *     for (;;) {
 *         int r = zo_next_observation(link, 0, &o); // 0: wait up to the run's silence limit
 *         if (r == ZO_STOP) break;                  // the run is over: exit 0
 *         if (r == ZO_TIMEOUT) { fprintf(stderr, "ctl: error: the run fell silent\n"); return 1; }
 *         if (r != ZO_OK) { fprintf(stderr, "ctl: error: %s\n", zo_last_error()); return 1; }
 *         compute(o.z, o.z_len, action);            // o.z is valid until the next call
 *         if (zo_send_action(link, action, act_width) != ZO_OK) { ...as above... }
 *     }
 *     zo_close(link);
 *
 * Every action must answer the observation before it, be zo_act_width() wide and finite,
 * and should arrive before the next instant (o.next_due_ns): the plant measures how late it
 * is and, with faithful actuation, holds the previous action until it arrives.
 *
 * Errors are caught in two places. The library refuses what it can check on its own and
 * returns ZO_ERROR (or NULL) with zo_last_error set; nothing reaches the plant then. What it
 * does not check, the plant does when the action arrives, and a breach stops the whole run
 * (exit 1, naming the controller and the field): this process gets no error return then, it
 * is ended with the run (SIGKILL). Each function below lists both. On failure, write one line
 * "PROGRAM: error: WHY" to stderr and exit 1: zo quotes WHY as the reason the run stopped.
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

/* Return values of zo_next_observation and zo_send_action. ZO_TIMEOUT is not a failure:
 * it sets no zo_last_error (which still holds an older failure's text, if any). */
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

/* Connects to the run in this process's environment (ZO_SESSION, ZO_CONTRACT_VERSION,
 * ZO_OBS_WIDTH, ZO_ACT_WIDTH, ZO_WAIT, ZO_POLL_WINDOW_US, ZO_TIMEOUT_S; ZO_CPU optional) and
 * says hello to the plant. Tunes the calling thread as the built-in controller does (timer
 * slack 1 ns, SCHED_FIFO 50 where permitted, pinned to ZO_CPU; a refusal is not an error), so
 * run the loop on that thread, and start any helper threads before: they would inherit
 * SCHED_FIFO. Call it once everything else is ready: it opens the observation subscriber
 * last, and that starts the run's clock (IPC.md, "The clock"); but within the plant's hello
 * limit (5 s from when the plant listens; an hour online).
 *
 * Caught here (NULL, zo_last_error set): a ZO_* variable missing or malformed, another
 * contract version in ZO_CONTRACT_VERSION, widths over the messages' capacities, no plant
 * listening for the hello within ZO_TIMEOUT_S, an iceoryx2 failure.
 * Caught by the plant only: a hello it refuses (the version is the library's, already
 * compared with ZO_CONTRACT_VERSION, and the widths are ZO_OBS_WIDTH and ZO_ACT_WIDTH, so it
 * passes unless the environment was altered), and a hello after the plant's limit. */
zo_link *zo_connect(void);
int zo_obs_width(const zo_link *link);
int zo_act_width(const zo_link *link);
/* Waits until deadline_ns (CLOCK_MONOTONIC; 0: ZO_TIMEOUT_S from now), sleeping until the
 * observation is due and then polling as ZO_WAIT says. When it has fallen behind it returns
 * the newest observation waiting and drops the older ones (they are stale). Any earlier
 * observation's z is no longer valid after the call.
 *
 * ZO_OK: *out is filled. ZO_STOP: the run is over; zo_close and exit 0.
 * ZO_TIMEOUT: nothing came by the deadline. With deadline 0 the run has stopped or died
 * (usually zo has ended this process before then): exit 1, never wait on or reconnect.
 * With a deadline of your own the run may go on: call again; an observation not yet
 * answered can still be answered by zo_send_action. Keep the plant's 5 s limit for an owed
 * action in mind.
 * ZO_ERROR (caught here, zo_last_error set): a NULL link or out, an observation whose z_len
 * exceeds the message's capacity or differs from ZO_OBS_WIDTH (the adversary's fault), an
 * iceoryx2 failure. Exit 1.
 * The plant checks nothing here: it only waits for the action owed, up to 5 s. */
int zo_next_observation(zo_link *link, uint64_t deadline_ns, zo_observation *out);
/* Sends the action answering the last observation received: len == zo_act_width(link). The
 * library fills in its seq, release_ns, sent_ns, observation_hop_ns and cpu_ns, so it can
 * send neither a stale sequence number nor one ahead. ZO_OK means published, not accepted.
 *
 * ZO_ERROR (caught here, zo_last_error set): before anything is sent, a NULL link or action,
 * len other than zo_act_width (the observation can still be answered: call again with the
 * right width), or no observation to answer (before the first, or a second action for one);
 * or an iceoryx2 failure. Exit 1, but for a width you can correct.
 * Caught by the plant only, stopping the run: an entry that is not finite (NaN, +-inf; check
 * them yourself), and no action for 5 s while one is owed. An action that arrives after the
 * next instant is no error: the plant counts a deadline miss (and, with faithful actuation,
 * drops one that comes after it gave up on it). */
int zo_send_action(zo_link *link, const double *action, size_t len);
void zo_close(zo_link *link);

#ifdef __cplusplus
}
#endif

#endif
