/* Nexus 10011 Mecanum kit firmware for the ATmega328P (16 MHz), plain avr-libc (no Arduino core).
 *
 * - four quadrature encoders on pin-change interrupts (x4 decoding, 3072 counts per wheel turn)
 * - per-wheel speed PID every 10 ms (as the vendor's MotorWheel/PID_Beta6 library), PWM + DIR out;
 *   it never drives a stopping wheel through zero (integral_term), its duty keeps the motor's
 *   moment within the driver's current limit (within_current_limit), and its set point ramps from
 *   one SET_WHEEL_SPEEDS to the next (ramp_command), so commands that arrive unevenly are no staircase
 * - the host protocol v1 (nx_codec.c, ../../docs/protocol.md) on UART0 at 115200 baud, received
 *   into a ring buffer by the RX interrupt and sent from a ring buffer by the UDRE interrupt
 * - command watchdog: no valid motion command for 250 ms -> WATCHDOG status flag, the set points
 *   go to zero along a bounded deceleration and jerk profile (stop_begin), then the motors stop
 * - AVR hardware watchdog (120 ms) against a hung main loop
 * - FEEDBACK streamed at the period set by SET_STREAM
 * Pins and motor/encoder signs: config.h.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/wdt.h>
#include <math.h>
#include <stdint.h>
#include <string.h>
#include <util/atomic.h>

#include "config.h"
#include "nx_codec.h"

#define TWO_PI 6.28318530718f

/* ------------------------------------------------------------------------------------ reset */
/* Save the reset cause and stop the watchdog before main (a watchdog reset leaves it running). */
uint8_t mcusr_at_boot __attribute__((section(".noinit")));
void early_init(void) __attribute__((naked, used, section(".init3")));
void early_init(void)
{
    mcusr_at_boot = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

/* ------------------------------------------------------------------------------------- time */
static volatile uint32_t ms_now;
static volatile uint8_t control_due;

ISR(TIMER0_COMPA_vect)
{
    static uint8_t sub;
    ++ms_now;
    if (++sub >= CONTROL_PERIOD_MS) {
        sub = 0;
        control_due = 1;
    }
}

static uint32_t millis(void)
{
    uint32_t t;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { t = ms_now; }
    return t;
}

/* --------------------------------------------------------------------------------- encoders */
/* The vendor's phase convention (Nexus Robot MotorWheel library, its irqISR macro for the Faulhaber
 * motors): it counts on encoder A's rising edge only and takes the motor's direction from the level
 * of B at that edge, B high = "advance" = the sense its runPWM drives with DIR HIGH (DIR_ADVANCE).
 * So a motor driven in its positive sense (DIR_POSITIVE_LEVEL) shows B leading A, and the x4 decoding
 * here counts up exactly then: with the two bits read as s = B << 1 | A, the forward sequence is
 * 0 -> 2 -> 3 -> 1 -> 0, each +1 in quad_step[old << 2 | new].
 * Wheel order 0 FL, 1 FR, 2 RL, 3 RR.
 * The interrupts keep 16-bit counts (fewer registers to save, a shorter add); read_counts extends
 * them to 32 bits every control period, long before they could wrap (5 s at 15 rad/s). */
static volatile uint16_t enc_raw[4];
static uint8_t pinc_last, pind_last; /* encoder pin levels at the previous pin-change interrupt */
static const int8_t quad_step[16] = {0, -1, 1, 0, 1, 0, 0, -1, -1, 0, 0, 1, 0, 1, -1, 0};

/* The two pins at bit_a, bit_a + 1 of a port as bits 0, 1. avr-gcc -Os turns a shift by 4 into a
 * 4-pass loop on the int-promoted value; a nibble swap does it in one cycle. */
static inline __attribute__((always_inline)) uint8_t low_pair(uint8_t port, uint8_t bit_a)
{
    if (bit_a == 4u)
        return __builtin_avr_swap(port) & 3u;
    return (uint8_t)(port >> bit_a) & 3u;
}

/* One wheel's x4 step from its two pins at bit_a (A) and bit_a + 1 (B) of a port's old and new
 * levels. Always inlined with constant bits (a call and variable shifts cost more than the work)
 * and only for the wheels whose pins changed: one table lookup and one 16-bit add. */
static inline __attribute__((always_inline)) void enc_step(uint8_t w, uint8_t old, uint8_t pins, uint8_t bit_a)
{
    uint8_t from = low_pair(old, bit_a), to = low_pair(pins, bit_a);
    enc_raw[w] += (uint16_t)(int16_t)quad_step[(uint8_t)(from << 2) | to];
}

ISR(PCINT2_vect) /* port D: FL A=PD4, B=PD5 */
{
    uint8_t pins = PIND, old = pind_last;
    pind_last = pins;
    enc_step(0, old, pins, 4);
}

ISR(PCINT1_vect) /* port C: RL A=PC0 B=PC1, RR A=PC2 B=PC3, FR A=PC4 B=PC5 */
{
    uint8_t pins = PINC, old = pinc_last, changed = pins ^ old;
    pinc_last = pins;
    if (changed & 0x03u)
        enc_step(2, old, pins, 0);
    if (changed & 0x0Cu)
        enc_step(3, old, pins, 2);
    if (changed & 0x30u)
        enc_step(1, old, pins, 4);
}

static const int8_t encoder_sign[4] = {ENCODER_SIGN_FL, ENCODER_SIGN_FR, ENCODER_SIGN_RL, ENCODER_SIGN_RR};
static const int8_t motor_sign[4] = {MOTOR_SIGN_FL, MOTOR_SIGN_FR, MOTOR_SIGN_RL, MOTOR_SIGN_RR};

/* counts with the encoder signs applied (positive = the wheel drives forward); main loop only.
 * Kept unsigned so that they wrap without UB. */
static void read_counts(uint32_t out[4])
{
    static uint32_t count[4];
    static uint16_t raw_seen[4];
    uint16_t raw[4];
    uint8_t w;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        for (w = 0; w < 4; ++w)
            raw[w] = enc_raw[w];
    }
    for (w = 0; w < 4; ++w) {
        count[w] += (uint32_t)(int32_t)(int16_t)(uint16_t)(raw[w] - raw_seen[w]);
        raw_seen[w] = raw[w];
        out[w] = encoder_sign[w] < 0 ? 0u - count[w] : count[w];
    }
}

/* ----------------------------------------------------------------------------------- motors */
static void motor_write(uint8_t w, float u) /* u in -1..1, positive drives forward */
{
    uint8_t duty, positive, level;
    if (motor_sign[w] < 0)
        u = -u;
    positive = u >= 0.0f;
    if (!positive)
        u = -u;
    if (u > 1.0f)
        u = 1.0f;
    duty = (uint8_t)(u * 255.0f + 0.5f);
    level = positive ? DIR_POSITIVE_LEVEL : !DIR_POSITIVE_LEVEL;
    switch (w) {
    case 0: /* FL: PWM PD3/OC2B, DIR PD2 */
        OCR2B = duty;
        if (level) PORTD |= _BV(PD2); else PORTD &= (uint8_t)~_BV(PD2);
        break;
    case 1: /* FR: PWM PB2/OC1B, DIR PD7 */
        OCR1B = duty;
        if (level) PORTD |= _BV(PD7); else PORTD &= (uint8_t)~_BV(PD7);
        break;
    case 2: /* RL: PWM PB3/OC2A, DIR PB4 */
        OCR2A = duty;
        if (level) PORTB |= _BV(PB4); else PORTB &= (uint8_t)~_BV(PB4);
        break;
    default: /* RR: PWM PB1/OC1A, DIR PB0 */
        OCR1A = duty;
        if (level) PORTB |= _BV(PB0); else PORTB &= (uint8_t)~_BV(PB0);
        break;
    }
}

/* ------------------------------------------------------------------------------------- UART */
#define RX_SIZE 64u  /* powers of two */
#define TX_SIZE 128u
static volatile uint8_t rx_buf[RX_SIZE], tx_buf[TX_SIZE];
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static volatile uint8_t rx_fault; /* overrun, framing error or full ring since last FEEDBACK */

ISR(USART_RX_vect)
{
    uint8_t status = UCSR0A, byte = UDR0, next = (uint8_t)((rx_head + 1u) & (RX_SIZE - 1u));
    if (status & (_BV(FE0) | _BV(DOR0)))
        rx_fault = 1;
    if (next == rx_tail) {
        rx_fault = 1;
        return;
    }
    rx_buf[rx_head] = byte;
    rx_head = next;
}

ISR(USART_UDRE_vect)
{
    if (tx_head == tx_tail) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[tx_tail];
    tx_tail = (uint8_t)((tx_tail + 1u) & (TX_SIZE - 1u));
}

static uint16_t tx_dropped;

static void uart_send(const uint8_t *data, uint8_t n) /* whole frame or nothing, never blocks */
{
    uint8_t used, i;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE) { used = (uint8_t)((tx_head - tx_tail) & (TX_SIZE - 1u)); }
    if ((uint8_t)(TX_SIZE - 1u - used) < n) {
        ++tx_dropped;
        return;
    }
    for (i = 0; i < n; ++i) {
        tx_buf[tx_head] = data[i];
        tx_head = (uint8_t)((tx_head + 1u) & (TX_SIZE - 1u));
    }
    UCSR0B |= _BV(UDRIE0);
}

static int16_t uart_read(void)
{
    uint8_t b;
    if (rx_tail == rx_head)
        return -1;
    b = rx_buf[rx_tail];
    rx_tail = (uint8_t)((rx_tail + 1u) & (RX_SIZE - 1u));
    return b;
}

/* ---------------------------------------------------------------------------------- battery */
static uint16_t battery_mv;

static void battery_poll(void)
{
#if BATTERY_ADC_CHANNEL >= 0
    if (!(ADCSRA & _BV(ADSC))) {
        uint16_t adc = ADC;
        uint32_t mv = (uint32_t)adc * (uint32_t)(5000.0f * BATTERY_DIVIDER) / 1023u;
        battery_mv = (uint16_t)(battery_mv ? (3u * battery_mv + mv) / 4u : mv);
        ADCSRA |= _BV(ADSC);
    }
#endif
}

/* ---------------------------------------------------------------------------------- control */
enum { MODE_STOPPED, MODE_SPEED, MODE_PWM, MODE_STOPPING };
static uint8_t mode = MODE_STOPPED;
static int16_t target_mrad[4];   /* the last SET_WHEEL_SPEEDS (or the watchdog stop's set points) */
static float setpoint[4];        /* rad/s: what the PID follows, ramped towards target_mrad */
static int16_t duty_permille[4];
static float kp = PID_KP, ki = PID_KI, kd = PID_KD;
static float integ[4], prev_err[4], speed[4];
static int8_t direction[4]; /* sign of each wheel's last non-zero set point (kept across resets) */
static int8_t pegged[4];    /* +1 / -1: the last output was held at the current limit's high / low */
/* The watchdog's stop: the set points (or SET_PWM duties) at the trip times a common factor that
 * goes from 1 to 0; its rate (-d factor/dt) and limits are per unit of the factor. */
static uint8_t stop_pwm;
static int16_t stop_base[4];
static float stop_scale, stop_rate, stop_decel, stop_jerk;
static uint32_t history[SPEED_WINDOW][4];
static uint8_t history_i;
static uint8_t saturated;
static uint8_t runaway;          /* bit w: wheel w tripped the runaway guard; latched until CLEAR */
static uint8_t runaway_periods[4];
static float runaway_least_lag[4]; /* least lag (speed against the drive) since the output pushed */
static float runaway_target[4];    /* the set point the guard saw last period */
static int8_t runaway_sense[4];    /* and the sense it judged by */

static void runaway_restart(uint8_t w) /* a new run: no error seen yet */
{
    runaway_periods[w] = 0;
    runaway_least_lag[w] = 1e9f;
}

static void reset_controllers(void)
{
    uint8_t w;
    memset(integ, 0, sizeof integ);
    memset(prev_err, 0, sizeof prev_err);
    memset(pegged, 0, sizeof pegged);
    for (w = 0; w < 4; ++w)
        runaway_restart(w);
}

/* ------------------------------------------------------------------------- set-point ramp */
/* The law of mecanum_kinematics.setpoint (the host's simulator and emulator run the same): a
 * SET_WHEEL_SPEEDS that changes a wheel's target sets the rate at which its set point moves there,
 * never past it:
 *   max(min(step / period, mean rate over the last RAMP_WINDOW commands), left / RAMP_CATCH_UP)
 * The first is right for commands sent evenly that arrive unevenly, the second for commands that
 * each sample a profile at their own uneven instant; the lesser never outruns a ramp sampled either
 * way. The last finishes a lagging set point (or a step) in RAMP_CATCH_UP_MS. A command that leaves
 * a wheel's target as it was keeps its rate. */
static float ramp_rate[4];                       /* rad/s^2 */
static float ramp_period = RAMP_START_PERIOD_MS * 1e-3f; /* s: the host's command period, kept */
static int16_t ramp_past[RAMP_WINDOW][4];        /* the last RAMP_WINDOW targets, mrad/s */
static uint32_t ramp_past_ms[RAMP_WINDOW];       /* and when they came */
static uint8_t ramp_oldest;

static void ramp_hold(void) /* set points at the targets, no ramp (the watchdog's stop steps them) */
{
    uint8_t w;
    for (w = 0; w < 4; ++w) {
        setpoint[w] = target_mrad[w] * 1e-3f;
        ramp_rate[w] = 0.0f;
    }
}

/* The loop takes over where the wheels are: set points and targets at the measured speeds, as if
 * held there for RAMP_WINDOW commands one period apart. */
static void ramp_start(uint32_t now)
{
    uint32_t period_ms = (uint32_t)(ramp_period * 1000.0f + 0.5f);
    uint8_t w, k;
    for (w = 0; w < 4; ++w) {
        float v = speed[w];
        if (v > NX_MAX_SPEED_MRAD * 1e-3f) v = NX_MAX_SPEED_MRAD * 1e-3f;
        if (v < -NX_MAX_SPEED_MRAD * 1e-3f) v = -NX_MAX_SPEED_MRAD * 1e-3f;
        target_mrad[w] = (int16_t)(v * 1000.0f);
    }
    ramp_hold();
    for (k = 0; k < RAMP_WINDOW; ++k) {
        memcpy(ramp_past[k], target_mrad, sizeof target_mrad);
        ramp_past_ms[k] = now - (RAMP_WINDOW - k) * period_ms;
    }
    ramp_oldest = 0;
}

static void ramp_command(const int16_t *to, uint32_t now)
{
    uint32_t interval = now - ramp_past_ms[(ramp_oldest + RAMP_WINDOW - 1u) % RAMP_WINDOW];
    float span = (float)(now - ramp_past_ms[ramp_oldest]) * 1e-3f;
    uint8_t w;
    if (interval <= RAMP_MAX_PERIOD_MS) /* a longer gap is a pause, not a period */
        ramp_period += ((interval < RAMP_MIN_PERIOD_MS ? RAMP_MIN_PERIOD_MS : interval) * 1e-3f - ramp_period) *
                       RAMP_PERIOD_WEIGHT;
    if (span < RAMP_WINDOW * RAMP_MIN_PERIOD_MS * 1e-3f)
        span = RAMP_WINDOW * RAMP_MIN_PERIOD_MS * 1e-3f;
    for (w = 0; w < 4; ++w) {
        float target = to[w] * 1e-3f, step = fabsf(target - target_mrad[w] * 1e-3f);
        if (step > 0.0f) {
            float own = step / ramp_period;
            float mean = fabsf(target - ramp_past[ramp_oldest][w] * 1e-3f) / span;
            float catch_up = fabsf(target - setpoint[w]) / (RAMP_CATCH_UP_MS * 1e-3f);
            float rate = own < mean ? own : mean;
            ramp_rate[w] = rate > catch_up ? rate : catch_up;
        }
        target_mrad[w] = to[w];
    }
    memcpy(ramp_past[ramp_oldest], target_mrad, sizeof target_mrad);
    ramp_past_ms[ramp_oldest] = now;
    ramp_oldest = (uint8_t)((ramp_oldest + 1u) % RAMP_WINDOW);
}

static void ramp_step(float dt) /* one control period: towards the targets, exactly there once in reach */
{
    uint8_t w;
    for (w = 0; w < 4; ++w) {
        float target = target_mrad[w] * 1e-3f, room = ramp_rate[w] * dt, gap = target - setpoint[w];
        if (gap <= room && gap >= -room)
            setpoint[w] = target;
        else
            setpoint[w] += gap > 0.0f ? room : -room;
    }
}

static void stop_motors(void)
{
    uint8_t w;
    mode = MODE_STOPPED;
    memset(target_mrad, 0, sizeof target_mrad);
    ramp_hold();
    reset_controllers();
    for (w = 0; w < 4; ++w)
        motor_write(w, 0.0f);
}

static uint8_t speed_loop_on(void) /* the speed PIDs run: speed mode or the watchdog's stop from it */
{
    return mode == MODE_SPEED || (mode == MODE_STOPPING && !stop_pwm);
}

static uint8_t open_loop_on(void) /* the SET_PWM duties drive: PWM mode or the watchdog's stop from it */
{
    return mode == MODE_PWM || (mode == MODE_STOPPING && stop_pwm);
}

/* From the duties to the speed loop: each integral starts at the duty in force, so at set points at
 * the measured speeds the first output is that duty (from zero the motors would brake on their
 * back-EMF: a lurch). The no-overshoot rule still applies from the first period on (integrated,
 * brake_error). With ki = 0 no integral can hold a duty (it would stay a fixed offset): it starts
 * at zero and P alone takes over, not bumpless. */
static void take_over_from_duty(void)
{
    uint8_t w;
    reset_controllers();
    if (ki == 0.0f)
        return;
    for (w = 0; w < 4; ++w)
        integ[w] = duty_permille[w] * 1e-3f; /* |duty| <= 1 (motion_refused): within the clamp */
}

/* The watchdog's stop from the current set points (speed mode) or duties (PWM mode): a common
 * factor on all four wheels, so the vehicle keeps its direction of motion while it slows down. */
static void stop_begin(uint8_t pwm)
{
    const int16_t *from = pwm ? duty_permille : target_mrad;
    float peak = 0.0f; /* rad/s of the fastest wheel */
    uint8_t w;
    for (w = 0; w < 4 && !pwm; ++w) /* from the set points the PID follows (a ramp is done by now) */
        target_mrad[w] = (int16_t)(setpoint[w] * 1000.0f);
    for (w = 0; w < 4; ++w) {
        float v = (float)(from[w] < 0 ? -from[w] : from[w]);
        stop_base[w] = from[w];
        if (v > peak)
            peak = v;
    }
    peak *= pwm ? MOTOR_FULL_DUTY_RAD_S * 1e-3f : 1e-3f;
    if (peak <= 0.0f) {
        stop_motors();
        return;
    }
    stop_pwm = pwm;
    stop_scale = 1.0f;
    stop_rate = 0.0f;
    stop_decel = STOP_DECEL_RAD_S2 / peak;
    stop_jerk = STOP_JERK_RAD_S3 / peak;
    mode = MODE_STOPPING;
}

/* One period of the stop (the law of kinematics_node's stop profile): the fastest decrease of the
 * factor within the deceleration limit that can still be eased off at the jerk limit by standstill,
 * the rate changing by at most jerk * dt. The factor never goes below 0: no set point changes sign. */
static float stop_profile_advance(float dt)
{
    float u = stop_scale, jdt = stop_jerk * dt, rate, left;
    float fits = 2.0f * stop_jerk * u / (jdt + sqrtf(jdt * jdt + 2.0f * stop_jerk * u));
    rate = stop_rate - jdt > fits ? stop_rate - jdt : fits;
    if (rate > stop_rate + jdt)
        rate = stop_rate + jdt;
    if (rate > stop_decel)
        rate = stop_decel;
    left = u - rate * dt;
    if (left <= 1e-6f) { /* the last bit, within the deceleration limit */
        rate = u / dt < stop_decel ? u / dt : stop_decel;
        left = rate < u / dt ? u - rate * dt : 0.0f;
    }
    stop_scale = left;
    stop_rate = left > 0.0f ? rate : 0.0f;
    return left;
}

/* The stop's set points (or duties) for this period; at the end of the profile all motors stop. */
static void stop_step(float dt)
{
    float s = stop_profile_advance(dt);
    int16_t *to = stop_pwm ? duty_permille : target_mrad;
    uint8_t w;
    if (s <= 0.0f) {
        stop_motors();
        return;
    }
    for (w = 0; w < 4; ++w)
        to[w] = (int16_t)((float)stop_base[w] * s); /* truncated toward zero, never across it */
    if (!stop_pwm)
        ramp_hold();
}

/* The rule that keeps a stop from overshooting zero (the simulator's SpeedPID follows the same):
 * at set point 0 while the wheel still turns the way it was last driven it is braking: P alone
 * brakes it, an integral that pushes that way is dropped, nothing is integrated. Its error is the
 * speed it still has that way by the lesser of the 40 ms window and the last period's counts (the
 * window lags about 20 ms: braking on it would push on for that long after the wheel stopped, into
 * reverse), 0 once the last period saw no count that way. */
static uint8_t braking(uint8_t w, float target)
{
    return target == 0.0f && speed[w] * (float)direction[w] > 0.0f;
}

static float brake_error(uint8_t w, float recent)
{
    float dir = (float)direction[w], along = recent * dir;
    if (along < 0.0f)
        along = 0.0f;
    if (along > speed[w] * dir)
        along = speed[w] * dir;
    if (integ[w] * dir > 0.0f)
        integ[w] = 0.0f;
    return -dir * along;
}

/* Otherwise the integral integrates (clamped to +-1 duty), and with a set point it never pushes
 * against it (a reversal starts from none); a wheel turning against the way it was driven (pushed
 * back) integrates as always and is held. While the last output was held at the current limit in
 * the error's direction it waits: the wheel cannot go faster, winding up would pass the set point. */
static float integrated(uint8_t w, float target, float err, float dt)
{
    float i = integ[w];
    if ((pegged[w] > 0 && err > 0.0f) || (pegged[w] < 0 && err < 0.0f))
        return i;
    i += ki * err * dt;
    if (i > 1.0f) i = 1.0f;
    if (i < -1.0f) i = -1.0f;
    if ((target > 0.0f && i < 0.0f) || (target < 0.0f && i > 0.0f))
        i = 0.0f;
    return i;
}

/* The duty u clipped to the duties that keep the moment M = G_u u - G_e omega within the driver's
 * limit at the measured speed (the DC motor of the thesis's sec. 4.4 relation, whose moment goes with
 * the current it says must stay in the 0.9 N m range), and within +-1. The interval always holds 0:
 * at speed its braking side is duty 0 (the back-EMF brake, as with the motors off), never a duty
 * along the motion, which constants set too low would turn from braking into driving. Notes where
 * it held the wheel (pegged) for the integral and the runaway guard. */
static float within_current_limit(uint8_t w, float u)
{
    const float per_speed = MOTOR_DAMPING_NMS / MOTOR_STALL_TORQUE_NM;
    const float margin = MOTOR_TORQUE_LIMIT_NM / MOTOR_STALL_TORQUE_NM;
    float neutral = per_speed * speed[w], high = neutral + margin, low = neutral - margin;
    if (high > 1.0f) high = 1.0f;
    if (high < 0.0f) high = 0.0f;
    if (low < -1.0f) low = -1.0f;
    if (low > 0.0f) low = 0.0f;
    pegged[w] = u >= high ? 1 : (u <= low ? -1 : 0);
    return u >= high ? high : (u <= low ? low : u);
}

/* Runaway guard, one wheel, one control period: 1 if its output is held at its limit (full duty or
 * the current limit: within_current_limit) toward the set point while its measured speed has fallen
 * back against that sense more than RUNAWAY_RISE_RAD_S from the furthest it got while the output
 * pushed that way, i.e. drive at the limit makes the measured speed move away from the set point
 * (or run the wrong way): the signature of a motor/encoder sign error (positive feedback), which the
 * current limit caps at a slow creep (about 1.4 rad/s), so the run is counted from the first push,
 * not from the first period at the limit. Judged on the speed, not the error: a loaded wheel at its
 * current limit lags a ramp (its error grows) but still speeds up toward the set point; a wheel that
 * accelerates, or holds a speed (a stall), never trips. A set point that comes back toward the wheel
 * (a ramp down, a stop) starts the run afresh: the wheel then slows as it should. At set point 0
 * "toward" is the error's own sense. */
static uint8_t runaway_suspect(uint8_t w, float target, float err, float u)
{
    float sense = target != 0.0f ? target : err;
    float lag = sense > 0.0f ? -speed[w] : speed[w]; /* grows as the speed moves against the drive */
    int8_t sign = sense > 0.0f ? 1 : -1;
    uint8_t pushing = sign > 0 ? u > 0.0f : u < 0.0f;
    /* a new run when the drive's sense turns or the set point comes back toward the wheel */
    uint8_t eased = sign != runaway_sense[w] ||
                    (sign > 0 ? target < runaway_target[w] : target > runaway_target[w]);
    runaway_target[w] = target;
    runaway_sense[w] = sign;
    if (!pushing || eased) { /* the next run starts afresh (a step that pegs at once is no runaway) */
        runaway_least_lag[w] = 1e9f;
        return 0;
    }
    if (lag < runaway_least_lag[w])
        runaway_least_lag[w] = lag;
    return (sign > 0 ? pegged[w] > 0 : pegged[w] < 0) && lag > runaway_least_lag[w] + RUNAWAY_RISE_RAD_S;
}

static void control(void) /* every CONTROL_PERIOD_MS */
{
    const float dt = CONTROL_PERIOD_MS * 1e-3f;
    const float rad_per_count = TWO_PI / (float)COUNTS_PER_TURN;
    uint32_t counts[4];
    uint8_t w, sat = 0, closed, open;
    if (mode == MODE_STOPPING)
        stop_step(dt);
    else
        ramp_step(dt);
    closed = speed_loop_on();
    open = open_loop_on();
    read_counts(counts);
    for (w = 0; w < 4; ++w) {
        int32_t delta = (int32_t)(counts[w] - history[history_i][w]);
        int32_t last = (int32_t)(counts[w] - history[(history_i + SPEED_WINDOW - 1u) % SPEED_WINDOW][w]);
        float u = 0.0f;
        speed[w] = (float)delta * rad_per_count / (SPEED_WINDOW * dt);
        history[history_i][w] = counts[w];
        if (setpoint[w] != 0.0f)
            direction[w] = setpoint[w] > 0.0f ? 1 : -1;
        if (closed && direction[w] != 0) { /* a wheel never driven since boot is left alone */
            float target = setpoint[w], err, deriv;
            if (braking(w, target)) {
                err = brake_error(w, (float)last * rad_per_count / dt);
            } else {
                err = target - speed[w];
                integ[w] = integrated(w, target, err, dt);
            }
            deriv = (err - prev_err[w]) / dt;
            prev_err[w] = err;
            u = within_current_limit(w, kp * err + integ[w] + kd * deriv);
            runaway_periods[w] = runaway_suspect(w, target, err, u) ? runaway_periods[w] + 1u : 0u;
            if (runaway_periods[w] >= RUNAWAY_PERIODS)
                runaway |= (uint8_t)(1u << w);
        } else if (open) {
            u = duty_permille[w] * 1e-3f;
        }
        if (u >= 1.0f || u <= -1.0f || (closed && pegged[w] != 0)) /* full duty or the current limit */
            sat = 1;
        motor_write(w, u);
    }
    history_i = (uint8_t)((history_i + 1u) % SPEED_WINDOW);
    saturated = sat;
    if (runaway && closed) /* all four stop: the vehicle must not go on with three */
        stop_motors();
    battery_poll();
}

/* --------------------------------------------------------------------------------- protocol */
static nx_decoder_t decoder;
static uint8_t tx_seq;
static uint8_t ready;       /* HELLO received since reset */
static uint8_t estop;
static uint8_t watchdog_tripped = 1; /* motors stopped for want of commands (also at boot) */
static uint8_t rx_error;    /* bad frames or bytes since the last FEEDBACK */
static uint8_t boot_flags;  /* BOOTED, WDT_RESET */
static uint32_t last_command_ms;
static uint16_t stream_period;
static uint32_t next_feedback_ms;

static void send(uint8_t type, const uint8_t *payload, uint8_t len)
{
    uint8_t wire[NX_MAX_FRAME];
    uint8_t n = nx_encode(NX_PROTOCOL_VERSION, type, tx_seq++, payload, len, wire);
    if (n)
        uart_send(wire, n);
}

static void ack(uint8_t seq)
{
    uint8_t p[NX_LEN_ACK];
    send(NX_ACK, p, nx_pack_ack(seq, p));
}

static void nak(uint8_t seq, uint8_t error)
{
    uint8_t p[NX_LEN_NAK];
    send(NX_NAK, p, nx_pack_nak(seq, error, p));
}

static uint8_t status_flags(void)
{
    uint8_t s = boot_flags;
    if (watchdog_tripped) s |= NX_ST_WATCHDOG;
    if (estop) s |= NX_ST_ESTOP;
    if (mode == MODE_PWM) s |= NX_ST_PWM_MODE;
    if (saturated) s |= NX_ST_SATURATED;
    if (battery_mv && battery_mv < BATTERY_LOW_MV) s |= NX_ST_LOW_BATTERY;
    if (rx_error) s |= NX_ST_RX_ERROR;
    return s;
}

static void send_feedback(uint32_t now)
{
    nx_feedback_t fb;
    uint8_t p[NX_LEN_FEEDBACK], w;
    uint32_t counts[4];
    read_counts(counts);
    fb.time_ms = (uint16_t)now;
    for (w = 0; w < 4; ++w) {
        float cs = speed[w] * NX_FEEDBACK_SPEED_PER_RAD_S;
        fb.counts[w] = (int32_t)counts[w];
        if (cs > NX_FEEDBACK_SPEED_MAX) cs = NX_FEEDBACK_SPEED_MAX;
        if (cs < -NX_FEEDBACK_SPEED_MAX) cs = -NX_FEEDBACK_SPEED_MAX;
        fb.cspeed[w] = (int16_t)(cs >= 0.0f ? cs + 0.5f : cs - 0.5f);
    }
    fb.status = status_flags();
    fb.runaway = runaway;
    fb.battery = (uint8_t)(battery_mv / 100u > 255u ? 255u : battery_mv / 100u);
    send(NX_FEEDBACK, p, nx_pack_feedback(&fb, p));
    rx_error = 0;
}

static uint8_t motion_refused(const nx_quad_t *q, int16_t limit)
{
    uint8_t w;
    if (!ready)
        return NX_NAK_NOT_READY;
    for (w = 0; w < 4; ++w)
        if (q->v[w] > limit || q->v[w] < -limit)
            return NX_NAK_VALUE_OUT_OF_RANGE;
    if (estop)
        return NX_NAK_ESTOP_ACTIVE;
    return 0;
}

static void handle(const nx_frame_t *f, uint32_t now)
{
    uint8_t err, w;
    nx_quad_t q;
    if (f->type == NX_HELLO && f->len == 0) { /* answered in any protocol version */
        nx_version_t v;
        uint8_t p[NX_LEN_VERSION];
        v.firmware[0] = FIRMWARE_VERSION_MAJOR;
        v.firmware[1] = FIRMWARE_VERSION_MINOR;
        v.firmware[2] = FIRMWARE_VERSION_PATCH;
        v.protocol = NX_PROTOCOL_VERSION;
        v.counts_per_turn = COUNTS_PER_TURN;
        ready = 1;
        boot_flags &= (uint8_t)~NX_ST_BOOTED;
        send(NX_VERSION, p, nx_pack_version(&v, p));
        return;
    }
    err = nx_check(f);
    if (err) {
        nak(f->seq, err);
        return;
    }
    switch (f->type) {
    case NX_SET_WHEEL_SPEEDS:
    case NX_SET_PWM:
        nx_unpack_quad(f->payload, &q);
        err = motion_refused(&q, f->type == NX_SET_PWM ? NX_MAX_DUTY_PERMILLE : NX_MAX_SPEED_MRAD);
        if (err)
            break;
        if (f->type == NX_SET_WHEEL_SPEEDS && runaway) {
            err = NX_NAK_RUNAWAY; /* open-loop SET_PWM stays allowed: it is how to diagnose it */
            break;
        }
        if (f->type == NX_SET_PWM) {
            if (mode != MODE_PWM)
                reset_controllers();
            mode = MODE_PWM;
            for (w = 0; w < 4; ++w)
                duty_permille[w] = q.v[w];
        } else {
            uint8_t closing = !speed_loop_on();
            if (open_loop_on())
                take_over_from_duty();
            else if (closing)
                reset_controllers();
            if (closing)
                ramp_start(now);
            mode = MODE_SPEED;
            ramp_command(q.v, now);
        }
        last_command_ms = now;
        watchdog_tripped = 0;
        break;
    case NX_SET_PID: {
        nx_pid_t pid;
        nx_unpack_pid(f->payload, &pid);
        /* NaN fails every comparison, +inf exceeds the limit */
        if (!(pid.kp >= 0.0f && pid.kp <= NX_MAX_PID_GAIN && pid.ki >= 0.0f && pid.ki <= NX_MAX_PID_GAIN &&
              pid.kd >= 0.0f && pid.kd <= NX_MAX_PID_GAIN)) {
            err = NX_NAK_VALUE_OUT_OF_RANGE;
            break;
        }
        kp = pid.kp;
        ki = pid.ki;
        kd = pid.kd;
        reset_controllers();
        break;
    }
    case NX_SET_STREAM: {
        uint16_t period = nx_unpack_stream(f->payload);
        if (period != 0 && (period < NX_MIN_STREAM_MS || period > NX_MAX_STREAM_MS)) {
            err = NX_NAK_VALUE_OUT_OF_RANGE;
            break;
        }
        stream_period = period;
        next_feedback_ms = now + period;
        break;
    }
    case NX_ESTOP:
        estop = 1;
        stop_motors();
        break;
    case NX_CLEAR:
        estop = 0;
        runaway = 0;
        break;
    case NX_HELLO: /* wrong length: nx_check already refused it */
        break;
    default: /* VERSION, FEEDBACK, ACK, NAK: board -> host only */
        err = NX_NAK_NOT_A_COMMAND;
        break;
    }
    if (err)
        nak(f->seq, err);
    else
        ack(f->seq);
}

/* ------------------------------------------------------------------------------------- init */
static void hardware_init(void)
{
    uint8_t w;
    uint32_t counts[4];
    /* motor outputs: PWM PD3, PB1, PB2, PB3; DIR PD2, PD7, PB0, PB4 */
    DDRD |= _BV(PD2) | _BV(PD3) | _BV(PD7);
    DDRB |= _BV(PB0) | _BV(PB1) | _BV(PB2) | _BV(PB3) | _BV(PB4);
    /* Timer1 and Timer2: 8-bit phase-correct PWM, prescaler 1: 16 MHz / 510 = 31.4 kHz, as the
     * vendor's demos set both timers for these coreless motors (their low winding inductance lets
     * the current ripple, and the heating of the winding, grow at a lower PWM frequency; above
     * 20 kHz the PWM is also inaudible) */
    TCCR1A = _BV(COM1A1) | _BV(COM1B1) | _BV(WGM10);
    TCCR1B = _BV(CS10);
    TCCR2A = _BV(COM2A1) | _BV(COM2B1) | _BV(WGM20);
    TCCR2B = _BV(CS20);
    OCR1A = OCR1B = 0;
    OCR2A = OCR2B = 0;
    /* Timer0: 1 kHz tick (CTC, prescaler 64, 250 counts) */
    TCCR0A = _BV(WGM01);
    TCCR0B = _BV(CS01) | _BV(CS00);
    OCR0A = 249;
    TIMSK0 = _BV(OCIE0A);
    /* encoders: inputs with pull-ups, pin-change interrupts */
    DDRD &= (uint8_t)~(_BV(PD4) | _BV(PD5));
    PORTD |= _BV(PD4) | _BV(PD5);
    DDRC &= (uint8_t)~0x3Fu;
    PORTC |= 0x3Fu;
    pind_last = PIND;
    pinc_last = PINC;
    PCMSK2 = _BV(PCINT20) | _BV(PCINT21);
    PCMSK1 = 0x3Fu; /* PCINT8..13 */
    PCICR = _BV(PCIE1) | _BV(PCIE2);
    /* UART0: 115200 8N1, double speed (UBRR 16: 117647 baud, +2.1 %, the Arduino setting) */
    UCSR0A = _BV(U2X0);
    UBRR0 = (uint16_t)((F_CPU + 4ul * UART_BAUD) / (8ul * UART_BAUD) - 1ul);
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
#if BATTERY_ADC_CHANNEL >= 0
    ADMUX = _BV(REFS0) | (BATTERY_ADC_CHANNEL & 0x0F);
    ADCSRA = _BV(ADEN) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0) | _BV(ADSC);
#endif
    read_counts(counts);
    for (w = 0; w < SPEED_WINDOW; ++w)
        memcpy(history[w], counts, sizeof counts);
    for (w = 0; w < 4; ++w)
        motor_write(w, 0.0f);
}

int main(void)
{
    nx_frame_t frame;
    boot_flags = NX_ST_BOOTED | ((mcusr_at_boot & _BV(WDRF)) ? NX_ST_WDT_RESET : 0);
    nx_decoder_init(&decoder);
    hardware_init();
    sei();
    wdt_enable(WDTO_120MS);
    for (;;) {
        int16_t byte;
        uint32_t now;
        wdt_reset();
        now = millis();
        while ((byte = uart_read()) >= 0) {
            uint8_t ev = nx_decoder_feed(&decoder, (uint8_t)byte, &frame);
            if (ev == NX_EV_FRAME)
                handle(&frame, now);
            else if (ev != NX_EV_NONE)
                rx_error = 1;
        }
        if (rx_fault) {
            rx_fault = 0;
            rx_error = 1;
        }
        if (control_due) {
            control_due = 0;
            control();
        }
        now = millis();
        if ((mode == MODE_SPEED || mode == MODE_PWM) && (uint32_t)(now - last_command_ms) >= NX_COMMAND_TIMEOUT_MS) {
            stop_begin(mode == MODE_PWM);
            watchdog_tripped = 1;
        }
        if (stream_period && (int32_t)(now - next_feedback_ms) >= 0) {
            send_feedback(now);
            next_feedback_ms += stream_period;
            if ((int32_t)(now - next_feedback_ms) >= 0) /* fell behind: skip, do not burst */
                next_feedback_ms = now + stream_period;
        }
    }
}
