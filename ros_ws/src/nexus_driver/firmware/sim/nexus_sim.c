/* Hardware-in-the-loop without hardware: runs the firmware ELF on simavr's ATmega328P (16 MHz) with
 * UART0 bridged to a pseudo-terminal (simavr's uart_pty part). Prints "PTY <path>" on stdout, then
 * runs until SIGINT/SIGTERM. Simulated time is throttled to wall-clock time (so the firmware's 250 ms
 * command watchdog and its FEEDBACK period mean what they say) unless --fast is given; when the host
 * is too slow the simulation simply runs slower (it never races to catch up: simulated time never
 * passes faster than wall-clock time, so a host's command rate always holds on the board's clock).
 *
 * Four simulated motors close the loop: every 50 us each motor's duty is read from its PWM compare
 * register and its DIR pin (vendor pin-out, config.h), a first-order motor (13 rad/s at the wheel at
 * full duty, 50 ms time constant) turns, and its quadrature encoder (3072 counts per wheel turn)
 * drives the encoder pins, so the firmware's pin-change decoding and speed PID run for real. The
 * encoder phase is the vendor's hardware's: a motor driven with DIR HIGH shows B leading A (the
 * Nexus MotorWheel library's ISR reads B at A's rising edge and calls B high "advance", the sense
 * its DIR_ADVANCE = HIGH drives), so a firmware that decodes the other phase runs away here as it
 * would on the kit. The right-side motors are mounted mirrored, as on the kit: their positive sense
 * drives the wheel backwards. --wheels PATH appends "t_ms fl fr rl rr cfl cfr crl crr" (wheel angles
 * in rad, positive = forward, i.e. the physical truth, then the encoder counts shown on the pins, in
 * each motor's own sense) every 20 ms of simulated time.
 * --stats PATH writes at exit what the firmware cost and set: per encoder interrupt vector the
 * number of interrupts and their cycles from the vector's first instruction to the end of RETI
 * (the 4-cycle interrupt response before the vector comes on top), the simulated cycles, and the
 * PWM frequency of Timer1 and Timer2 from their mode and prescaler registers.
 *   usage: nexus_sim firmware.elf [--fast] [--link PATH] [--wheels PATH] [--stats PATH] */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "avr_ioport.h"
#include "sim_avr.h"
#include "sim_cycle_timers.h"
#include "sim_elf.h"
#include "sim_time.h"
#include "parts/uart_pty.h"

#define F_CPU_HZ 16000000u
#define STEP_US 50u
#define COUNTS_PER_TURN 3072.0
#define WHEEL_MAX_SPEED 13.0 /* rad/s at full duty */
#define MOTOR_TAU 0.05       /* s */
#define TWO_PI 6.283185307179586

/* data-space addresses of the ATmega328P registers the motors read */
#define REG_PORTB 0x25
#define REG_PORTD 0x2B
#define REG_OCR1AL 0x88
#define REG_OCR1BL 0x8A
#define REG_OCR2A 0xB3
#define REG_OCR2B 0xB4
#define REG_TCCR1A 0x80
#define REG_TCCR1B 0x81
#define REG_TCCR2A 0xB0
#define REG_TCCR2B 0xB1
#define OPCODE_RETI 0x9518u
#define RETI_CYCLES 4u /* ATmega328P datasheet, instruction set summary */

typedef struct {
    uint8_t ocr, dir_reg, dir_bit;
    char enc_port;
    uint8_t pin_a, pin_b;
    int mount; /* +1: the motor's positive sense drives the wheel forward; -1: mirrored */
} motor_wiring_t;

static const motor_wiring_t wiring[4] = {
    {REG_OCR2B, REG_PORTD, 2, 'D', 4, 5, +1},  /* FL: vendor wheel1 */
    {REG_OCR1BL, REG_PORTD, 7, 'C', 4, 5, -1}, /* FR: vendor wheel4, mirrored */
    {REG_OCR2A, REG_PORTB, 4, 'C', 0, 1, +1},  /* RL: vendor wheel2 */
    {REG_OCR1AL, REG_PORTB, 0, 'C', 2, 3, -1}, /* RR: vendor wheel3, mirrored */
};

typedef struct {
    double speed, angle; /* motor sense, rad/s and rad at the wheel */
    long count;          /* encoder count currently shown on the pins */
} motor_t;

static motor_t motors[4];
static FILE *wheels_log;
static avr_cycle_count_t next_log;

/* The encoder levels are also declared as the pins' "external" state: simavr otherwise re-applies
 * the internal pull-ups to every input pin at each write to the PORT register (the firmware writes
 * PORTD for the DIR pins every 10 ms), which a real push-pull encoder output would override. */
static avr_ioport_external_t external[2] = {{'C', 0x3F, 0}, {'D', 0x30, 0}};

static void show_count(avr_t *avr, int w)
{
    static const uint8_t a_of[4] = {0, 0, 1, 1}, b_of[4] = {0, 1, 1, 0}; /* B leads A going up */
    const motor_wiring_t *wire = &wiring[w];
    avr_ioport_external_t *ext = &external[wire->enc_port == 'D'];
    int phase = (int)(((motors[w].count % 4) + 4) % 4);
    unsigned value = ext->value;
    value &= ~((1u << wire->pin_a) | (1u << wire->pin_b));
    value |= ((unsigned)a_of[phase] << wire->pin_a) | ((unsigned)b_of[phase] << wire->pin_b);
    ext->value = value & 0xFFu;
    avr_ioctl(avr, AVR_IOCTL_IOPORT_SET_EXTERNAL(wire->enc_port), ext);
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wire->enc_port), wire->pin_a), a_of[phase]);
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(wire->enc_port), wire->pin_b), b_of[phase]);
}

static avr_cycle_count_t motors_step(avr_t *avr, avr_cycle_count_t when, void *param)
{
    const double dt = STEP_US * 1e-6;
    int w;
    (void)param;
    for (w = 0; w < 4; ++w) {
        motor_t *m = &motors[w];
        double duty = avr->data[wiring[w].ocr] / 255.0;
        long target;
        if (!(avr->data[wiring[w].dir_reg] & (1u << wiring[w].dir_bit))) /* DIR_POSITIVE_LEVEL 1 */
            duty = -duty;
        m->speed += (duty * WHEEL_MAX_SPEED - m->speed) * dt / MOTOR_TAU;
        m->angle += m->speed * dt;
        target = (long)(m->angle * COUNTS_PER_TURN / TWO_PI);
        if (target != m->count) { /* one quadrature edge per step at most, as a real encoder */
            m->count += target > m->count ? 1 : -1;
            show_count(avr, w);
        }
    }
    if (wheels_log && when >= next_log) {
        next_log = when + avr_usec_to_cycles(avr, 20000);
        fprintf(wheels_log, "%llu %.5f %.5f %.5f %.5f %ld %ld %ld %ld\n",
                (unsigned long long)(when / (F_CPU_HZ / 1000u)), wiring[0].mount * motors[0].angle,
                wiring[1].mount * motors[1].angle, wiring[2].mount * motors[2].angle,
                wiring[3].mount * motors[3].angle, motors[0].count, motors[1].count, motors[2].count,
                motors[3].count);
        fflush(wheels_log);
    }
    return when + avr_usec_to_cycles(avr, STEP_US);
}

/* ------------------------------------------------------------ encoder interrupt cost */
typedef struct {
    const char *name;
    unsigned vector;            /* vector number: its first instruction is at vector * vector_size */
    unsigned long count;
    unsigned long long cycles;  /* sum over the interrupts */
    unsigned max, min;
} isr_probe_t;

static isr_probe_t isr_probes[2] = {{"PCINT1", 4, 0, 0, 0, ~0u}, {"PCINT2", 5, 0, 0, 0, ~0u}};
static isr_probe_t *isr_inside; /* AVR ISRs do not nest here (the firmware never sets I inside) */
static avr_cycle_count_t isr_start;

/* Called before each instruction (avr_run executes one): an ISR starts when the PC is at its
 * vector and ends with its RETI. */
static void isr_probe(const avr_t *avr)
{
    unsigned i;
    if (!isr_inside) {
        for (i = 0; i < 2; ++i)
            if (avr->pc == isr_probes[i].vector * avr->vector_size) {
                isr_inside = &isr_probes[i];
                isr_start = avr->cycle;
            }
        return;
    }
    if ((avr->flash[avr->pc] | (avr->flash[avr->pc + 1] << 8)) == OPCODE_RETI) {
        unsigned cycles = (unsigned)(avr->cycle - isr_start) + RETI_CYCLES;
        isr_inside->count++;
        isr_inside->cycles += cycles;
        if (cycles > isr_inside->max)
            isr_inside->max = cycles;
        if (cycles < isr_inside->min)
            isr_inside->min = cycles;
        isr_inside = NULL;
    }
}

/* 8-bit PWM frequency of a timer from its registers (phase correct: TOP 255 up and down, 510
 * counts per period; fast: 256), 0 if the timer runs no 8-bit PWM */
static double pwm_hz(const avr_t *avr, uint8_t tccra, uint8_t tccrb, const unsigned *prescalers)
{
    unsigned wgm = (avr->data[tccra] & 3u) | ((avr->data[tccrb] >> 1) & 0x0Cu);
    unsigned n = prescalers[avr->data[tccrb] & 7u];
    if (!n)
        return 0.0;
    if (wgm == 1u)
        return (double)F_CPU_HZ / (n * 510.0);
    if (wgm == 3u || wgm == 5u)
        return (double)F_CPU_HZ / (n * 256.0);
    return 0.0;
}

static void write_stats(const avr_t *avr, const char *path)
{
    static const unsigned t1[8] = {0, 1, 8, 64, 256, 1024, 0, 0}, t2[8] = {0, 1, 8, 32, 64, 128, 256, 1024};
    FILE *f = fopen(path, "w");
    unsigned i;
    if (!f) {
        fprintf(stderr, "nexus_sim: cannot write %s: %s\n", path, strerror(errno));
        return;
    }
    for (i = 0; i < 2; ++i) {
        const isr_probe_t *p = &isr_probes[i];
        fprintf(f, "isr %s count %lu cycles %llu max %u min %u\n", p->name, p->count, p->cycles, p->max,
                p->count ? p->min : 0u);
    }
    fprintf(f, "cycles %llu\n", (unsigned long long)avr->cycle);
    fprintf(f, "pwm timer1 %.1f timer2 %.1f\n", pwm_hz(avr, REG_TCCR1A, REG_TCCR1B, t1),
            pwm_hz(avr, REG_TCCR2A, REG_TCCR2B, t2));
    fclose(f);
}

static volatile sig_atomic_t stop_requested;

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    avr_t *avr;
    uart_pty_t pty;
    const char *elf = NULL, *link = NULL, *wheels = NULL, *stats = NULL;
    int fast = 0, i, state = cpu_Running;
    avr_cycle_count_t next_check = 0;
    double t0;

    for (i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--fast"))
            fast = 1;
        else if (!strcmp(argv[i], "--link") && i + 1 < argc)
            link = argv[++i];
        else if (!strcmp(argv[i], "--wheels") && i + 1 < argc)
            wheels = argv[++i];
        else if (!strcmp(argv[i], "--stats") && i + 1 < argc)
            stats = argv[++i];
        else
            elf = argv[i];
    }
    if (!elf) {
        fprintf(stderr, "usage: %s firmware.elf [--fast] [--link PATH] [--wheels PATH] [--stats PATH]\n", argv[0]);
        return 2;
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(elf, &fw) != 0) {
        fprintf(stderr, "nexus_sim: cannot read %s\n", elf);
        return 1;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) {
        fprintf(stderr, "nexus_sim: simavr has no atmega328p\n");
        return 1;
    }
    avr_init(avr);
    fw.frequency = F_CPU_HZ;
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU_HZ;

    if (wheels && !(wheels_log = fopen(wheels, "a"))) {
        fprintf(stderr, "nexus_sim: cannot open %s: %s\n", wheels, strerror(errno));
        return 1;
    }
    for (i = 0; i < 4; ++i)
        show_count(avr, i);
    avr_cycle_timer_register_usec(avr, STEP_US, motors_step, NULL);

    uart_pty_init(avr, &pty);
    uart_pty_connect(&pty, '0');
    if (link) {
        unlink(link);
        if (symlink(pty.port[0].slavename, link) != 0)
            fprintf(stderr, "nexus_sim: cannot link %s: %s\n", link, strerror(errno));
    }
    printf("PTY %s\n", pty.port[0].slavename);
    fflush(stdout);

    signal(SIGINT, on_signal);
    signal(SIGTERM, on_signal);
    t0 = now_s();
    while (!stop_requested && state != cpu_Done && state != cpu_Crashed) {
        isr_probe(avr);
        state = avr_run(avr);
        if (!fast && avr->cycle >= next_check) {
            double sim_s = (double)avr->cycle / F_CPU_HZ, wall_s = now_s() - t0;
            next_check = avr->cycle + F_CPU_HZ / 1000u; /* check every simulated ms */
            if (sim_s > wall_s + 0.002)
                usleep((useconds_t)((sim_s - wall_s) * 1e6));
            else if (sim_s < wall_s - 0.005) /* behind (busy host): never catch up in a burst, */
                t0 = now_s() - sim_s - 0.005; /* that would starve the firmware of host commands */
        }
    }
    if (link)
        unlink(link);
    /* no uart_pty_stop(): its pthread_kill/join can hang when the signal misses the select();
     * returning from main ends the pty thread with the process. */
    if (wheels_log)
        fclose(wheels_log);
    if (stats)
        write_stats(avr, stats);
    if (state == cpu_Crashed) {
        fprintf(stderr, "nexus_sim: the firmware crashed\n");
        return 1;
    }
    return 0;
}
