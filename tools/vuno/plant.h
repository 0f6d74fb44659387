/* plant.h: the motor, H-bridge and encoder model the virtual UNO drives.
 * Pure C on doubles, no simavr types: the harness feeds it register values and time steps. */
#ifndef VUNO_PLANT_H
#define VUNO_PLANT_H

#include <stdint.h>

enum plant_bridge { PLANT_L298N = 0, PLANT_TB6612 = 1 };
enum plant_drive { PLANT_COAST = 0, PLANT_FORWARD, PLANT_REVERSE, PLANT_BRAKE };

/* One direction of one motor: the steady wheel speed is gain * (|V| - deadband) above the dead band. */
struct plant_branch {
	double gain_rps_per_v;  /* wheel rev/s per volt above the dead band */
	double deadband_v;      /* lowest armature voltage that turns the wheel */
};

struct plant_motor {
	struct plant_branch fwd, rev;
	double gamma;           /* 1/s, the paper's decay constant while driven (1/gamma = time constant) */
	double load_rps2;       /* a constant load (friction, a slope): rev/s^2 against the motion */
	double invert;          /* non-zero: the encoder's A/B phase disagrees with the motor */
	/* state */
	double omega;           /* wheel speed, rev/s, signed */
	double pos;             /* wheel angle, revolutions, signed */
	int64_t quarter_true;   /* floor(pos * ppr * 4): where the encoder should be */
	int64_t quarter_out;    /* the quadrature state the pins show (follows quarter_true one step per tick) */
	uint64_t edges_a;       /* every edge emitted on channel A (both directions) */
	uint64_t edges_b;
	int64_t count_x4;       /* signed quadrature count as a x4 decoder would see it */
	/* last inputs, for reporting */
	enum plant_drive drive;
	double duty;            /* 0..1 */
	double volts;           /* signed average armature voltage */
};

struct plant {
	struct plant_motor m[2];     /* 0 = left, 1 = right */
	enum plant_bridge bridge;
	double supply_v;
	double gamma_coast, gamma_brake;
	double wheel_radius_m;
	uint32_t ppr;                /* encoder pulses per wheel revolution on each channel */
	int quadrature;              /* 1: channel B driven 90 degrees behind A */
};

/* Inputs for one motor, decoded from the AVR registers by the harness. */
struct plant_input {
	double duty;     /* PWM duty 0..1 on the enable / PWM pin */
	int in1, in2;    /* direction pin levels */
	int standby_ok;  /* TB6612 STBY high (ignored for the L298N) */
};

void plant_defaults(struct plant *p);
void plant_reset_state(struct plant *p);
/* Advance both motors by dt seconds with the given inputs. */
void plant_step(struct plant *p, const struct plant_input in[2], double dt);
/* Move the encoder outputs at most one quadrature state towards the wheel angle;
 * returns the bitmask of channels that changed: bit0 A, bit1 B. *a and *b get the new levels. */
int plant_encoder_advance(struct plant *p, int motor, int *a, int *b);
/* Pin levels of the current encoder output state. */
void plant_encoder_levels(const struct plant *p, int motor, int *a, int *b);
/* Steady-state speed (rev/s, signed) the model settles to for a signed armature voltage. */
double plant_steady_rps(const struct plant_motor *m, double volts);
const char *plant_drive_name(enum plant_drive d);

#endif
