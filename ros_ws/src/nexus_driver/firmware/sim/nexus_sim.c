/* Hardware-in-the-loop without hardware: runs the firmware ELF on simavr's ATmega328P (16 MHz) with
 * UART0 bridged to a pseudo-terminal (simavr's uart_pty part). Prints "PTY <path>" on stdout, then
 * runs until SIGINT/SIGTERM. Simulated time is throttled to wall-clock time (so the firmware's 250 ms
 * command watchdog and its FEEDBACK period mean what they say) unless --fast is given; when the host
 * is too slow the simulation simply runs behind.
 *   usage: nexus_sim firmware.elf [--fast] [--link PATH]   (PATH: a symlink to the pty) */
#include <errno.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "parts/uart_pty.h"

#define F_CPU_HZ 16000000u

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
    const char *elf = NULL, *link = NULL;
    int fast = 0, i, state = cpu_Running;
    avr_cycle_count_t next_check = 0;
    double t0;

    for (i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--fast"))
            fast = 1;
        else if (!strcmp(argv[i], "--link") && i + 1 < argc)
            link = argv[++i];
        else
            elf = argv[i];
    }
    if (!elf) {
        fprintf(stderr, "usage: %s firmware.elf [--fast] [--link PATH]\n", argv[0]);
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
        state = avr_run(avr);
        if (!fast && avr->cycle >= next_check) {
            double ahead = (double)avr->cycle / F_CPU_HZ - (now_s() - t0);
            next_check = avr->cycle + F_CPU_HZ / 1000u; /* check every simulated ms */
            if (ahead > 0.002)
                usleep((useconds_t)(ahead * 1e6));
        }
    }
    if (link)
        unlink(link);
    uart_pty_stop(&pty);
    avr_terminate(avr);
    if (state == cpu_Crashed) {
        fprintf(stderr, "nexus_sim: the firmware crashed\n");
        return 1;
    }
    return 0;
}
