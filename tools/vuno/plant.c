/* plant.c: two DC motors behind an H-bridge, with hall encoders, as first-order systems.
 * Speed follows the paper's model: w(t) = w0 e^(-gamma t) + w_st (1 - e^(-gamma t)). */
#include "plant.h"

#include <math.h>

void plant_defaults(struct plant *p)
{
	/* The two motors and their two directions differ, as the paper's calibration found:
	 * a few percent of gain and a dead band of roughly a volt. */
	p->m[0].fwd = (struct plant_branch){.gain_rps_per_v = 0.300, .deadband_v = 1.20};
	p->m[0].rev = (struct plant_branch){.gain_rps_per_v = 0.280, .deadband_v = 1.40};
	p->m[1].fwd = (struct plant_branch){.gain_rps_per_v = 0.270, .deadband_v = 1.50};
	p->m[1].rev = (struct plant_branch){.gain_rps_per_v = 0.290, .deadband_v = 1.30};
	p->m[0].gamma = 20.0;
	p->m[1].gamma = 18.0;
	p->m[0].load_rps2 = 0.0;
	p->m[1].load_rps2 = 0.0;
	p->m[0].invert = 0.0;
	p->m[1].invert = 0.0;
	p->bridge = PLANT_L298N;
	p->supply_v = 12.0;
	p->gamma_coast = 4.0;
	p->gamma_brake = 60.0;
	p->wheel_radius_m = 0.035;
	p->ppr = 330;
	p->quadrature = 0;
	plant_reset_state(p);
}

void plant_reset_state(struct plant *p)
{
	for (int i = 0; i < 2; i++) {
		struct plant_motor *m = &p->m[i];
		m->omega = 0.0;
		m->pos = 0.0;
		m->quarter_true = 0;
		m->quarter_out = 0;
		m->edges_a = 0;
		m->edges_b = 0;
		m->count_x4 = 0;
		m->drive = PLANT_COAST;
		m->duty = 0.0;
		m->volts = 0.0;
	}
}

double plant_steady_rps(const struct plant_motor *m, double volts)
{
	const struct plant_branch *b = volts >= 0.0 ? &m->fwd : &m->rev;
	double over = fabs(volts) - b->deadband_v;
	if (over <= 0.0)
		return 0.0;
	return (volts >= 0.0 ? 1.0 : -1.0) * b->gain_rps_per_v * over;
}

/* What the bridge does with the pins: which way it drives and how hard it brakes. */
static enum plant_drive bridge_decode(const struct plant *p, const struct plant_input *in,
		double *brake_strength)
{
	*brake_strength = 0.0;
	if (p->bridge == PLANT_TB6612) {
		if (!in->standby_ok)
			return PLANT_COAST;
		if (in->in1 && in->in2) {
			*brake_strength = 1.0;   /* short brake regardless of PWM */
			return PLANT_BRAKE;
		}
		if (!in->in1 && !in->in2)
			return PLANT_COAST;
		return in->in1 ? PLANT_FORWARD : PLANT_REVERSE;
	}
	/* L298N: the PWM is the enable pin; enable low lets the motor run free. */
	if (in->duty <= 0.0)
		return PLANT_COAST;
	if (in->in1 == in->in2) {
		*brake_strength = in->duty;
		return PLANT_BRAKE;
	}
	return in->in1 ? PLANT_FORWARD : PLANT_REVERSE;
}

void plant_step(struct plant *p, const struct plant_input in[2], double dt)
{
	for (int i = 0; i < 2; i++) {
		struct plant_motor *m = &p->m[i];
		double brake;
		enum plant_drive d = bridge_decode(p, &in[i], &brake);
		double target = 0.0, gamma;
		m->drive = d;
		m->duty = in[i].duty;
		m->volts = 0.0;
		if (d == PLANT_FORWARD || d == PLANT_REVERSE) {
			m->volts = (d == PLANT_FORWARD ? 1.0 : -1.0) * p->supply_v * in[i].duty;
			target = plant_steady_rps(m, m->volts);
			gamma = m->gamma;
		} else if (d == PLANT_BRAKE) {
			gamma = p->gamma_coast + (p->gamma_brake - p->gamma_coast) * brake;
		} else {
			gamma = p->gamma_coast;
		}
		/* exact solution of the first-order response over dt, and its integral for the angle */
		double decay = exp(-gamma * dt);
		double w0 = m->omega;
		m->omega = target + (w0 - target) * decay;
		m->pos += target * dt + (w0 - target) * (1.0 - decay) / gamma;
		/* the load slows the wheel by at most its speed: it never turns it the other way */
		if (m->load_rps2 > 0.0) {
			double slow = m->load_rps2 * dt;
			double mag = fabs(m->omega) - slow;
			m->omega = mag > 0.0 ? copysign(mag, m->omega) : 0.0;
		}
		m->quarter_true = (int64_t)floor((m->invert != 0.0 ? -m->pos : m->pos) * (double)p->ppr * 4.0);
	}
}

static void quarter_levels(int64_t q, int *a, int *b)
{
	int phase = (int)(((q % 4) + 4) % 4);
	*a = (phase == 1 || phase == 2);
	*b = (phase >= 2);
}

void plant_encoder_levels(const struct plant *p, int motor, int *a, int *b)
{
	quarter_levels(p->m[motor].quarter_out, a, b);
}

int plant_encoder_advance(struct plant *p, int motor, int *a, int *b)
{
	struct plant_motor *m = &p->m[motor];
	int a0, b0, changed = 0;
	quarter_levels(m->quarter_out, &a0, &b0);
	if (m->quarter_out == m->quarter_true) {
		*a = a0;
		*b = b0;
		return 0;
	}
	int step = m->quarter_true > m->quarter_out ? 1 : -1;
	m->quarter_out += step;
	m->count_x4 += step;
	quarter_levels(m->quarter_out, a, b);
	if (*a != a0) {
		changed |= 1;
		m->edges_a++;
	}
	if (*b != b0 && p->quadrature) {
		changed |= 2;
		m->edges_b++;
	}
	return changed;
}

const char *plant_drive_name(enum plant_drive d)
{
	switch (d) {
	case PLANT_FORWARD: return "fwd";
	case PLANT_REVERSE: return "rev";
	case PLANT_BRAKE: return "brake";
	default: return "coast";
	}
}
