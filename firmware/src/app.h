/* app.h: the firmware's main loop body: frames in, commands to the slot, control tick,
 * telemetry and replies out. Hardware-free (talks to board.h only), so it runs natively. */
#ifndef APP_H
#define APP_H

#include <stdint.h>

#include "cmdslot.h"
#include "control.h"
#include "settings.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint16_t crc_errors;
    uint16_t framing_errors;
    uint16_t stale_drives_dropped;
    uint16_t invalid_commands;
    uint16_t ttl_expiries;
    uint16_t ttl_clamped; /* DRIVE/RAW_PWM whose ttl_ms was above max_ttl_ms */
    uint16_t runaway_faults;
    uint16_t fault_refused; /* DRIVE/RAW_PWM dropped while the runaway fault held */
} app_counters_t;

void app_init(void);
/* One pass of the main loop; never blocks. */
void app_poll(void);

/* Read-only views for the native tests. */
const cmdslot_t *app_slot(void);
const settings_t *app_settings(void);
const control_t *app_control(void);
const app_counters_t *app_counters(void);
uint16_t app_status_flags(void);

#ifdef __cplusplus
}
#endif

#endif
