/*
 * rfpt_sup: the loop's supervisor (rfpt_controller/supervisor.py) in C++ for the board, on the
 * controller core's block hook (rfpt_ctrl.h, "Supervision"): the same detectors (stall, positive
 * feedback, saturation share over two windows, divergence with the recovery allowance after an
 * interruption, model health, the forecast's trust gate, iterations not contracting), the same
 * grades and answers, in the same order and arithmetic, so a controller supervised by it steps
 * exactly as one supervised by the Python class (test/test_board_supervisor.py). Events are kept as
 * codes (the faults' codes of rfpt_common/faults.py) with their time and one value; the texts are the
 * host's.
 *
 * No heap: the windows live in the storage (rfpt_sup_sizeof); a window longer than it holds is
 * refused by rfpt_sup_init and rfpt_sup_configure. The defaults hold the spec's longest windows
 * (saturation_stop_window_s 600 s, the others 60 s, at 10 ms blocks: 720 kB); a firmware build
 * defines smaller ones (RFPT_SUP_MAX_STOP_BLOCKS, RFPT_SUP_MAX_BLOCKS).
 */
#ifndef RFPT_SUP_H
#define RFPT_SUP_H

#include <stddef.h>

#include "rfpt_ctrl/rfpt_ctrl.h"

#ifdef __cplusplus
extern "C" {
#endif

/** The longest saturation_stop_window_s kept, in blocks; and of the other windows. */
#ifndef RFPT_SUP_MAX_STOP_BLOCKS
#define RFPT_SUP_MAX_STOP_BLOCKS 60000
#endif
#ifndef RFPT_SUP_MAX_BLOCKS
#define RFPT_SUP_MAX_BLOCKS 6000
#endif
/** Bytes that hold an rfpt_sup of this build (>= rfpt_sup_sizeof(): its windows and 4 KiB). */
#define RFPT_SUP_STORAGE_BYTES (8u * (5u * RFPT_SUP_MAX_BLOCKS + RFPT_SUP_MAX_STOP_BLOCKS) + 4096u)
/** Events kept (the first ones since reset; a safe stop ends the list). */
#define RFPT_SUP_MAX_EVENTS 16

typedef struct rfpt_sup rfpt_sup;

/** One event: kind 1 degrade, 2 safe stop; fault the code of rfpt_common/faults.py (16 STALL ...). */
typedef struct rfpt_sup_event {
  int kind;
  int fault;
  double t_s;
  double value; /**< the detail: stalled_s, velocity_rad_s, share, e_rad, error_ratio */
} rfpt_sup_event;

size_t rfpt_sup_sizeof(void);
size_t rfpt_sup_alignof(void);
/** Construct in storage with the controller's (validated) parameters; NULL: storage too small or a window too long. */
rfpt_sup* rfpt_sup_init(void* storage, size_t size, const rfpt_ctrl_params* p);
/** 1 when the windows of `p` fit this build's storage (rfpt_sup_init and rfpt_sup_configure take it). */
int rfpt_sup_fits(const rfpt_ctrl_params* p);
/** Take retuned thresholds (state kept; a window restarts when its length changes). 0, or -1 for a window too long. */
int rfpt_sup_configure(rfpt_sup* s, const rfpt_ctrl_params* p);
/** Everything back to the start (with the controller's reset). */
void rfpt_sup_reset(rfpt_sup* s);
/** Supervise `c` with it (rfpt_ctrl_set_supervision with pwm_limit - 0.5). */
int rfpt_sup_attach(rfpt_sup* s, rfpt_ctrl* c);
/** The grade (0 ok, 1 degraded, 2 stopped) and the events since reset. */
int rfpt_sup_grade(const rfpt_sup* s);
int rfpt_sup_event_count(const rfpt_sup* s);
int rfpt_sup_get_event(const rfpt_sup* s, int i, rfpt_sup_event* out);

#ifdef __cplusplus
}
#endif

#endif /* RFPT_SUP_H */
