/* The MCU program: the emitted policy's self-test, then instructions per control step counted
 * with SysTick on the processor clock. Under `qemu-system-arm -icount shift=0` the core runs
 * one instruction per ns and SysTick (25 MHz) advances once per 40 instructions; a loop of a
 * known instruction count checks that ratio on every run. */
#include <stdint.h>
#include <stdio.h>

#include "snn_policy.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018)
#define CALIBRATION_LOOPS 100000u

static uint32_t elapsed_ticks(uint32_t start) {
    return (start - SYST_CVR) & 0xFFFFFFu;  /* the 24-bit counter counts down */
}

/* Ticks of exactly 2 * CALIBRATION_LOOPS + 1 instructions (mov, then subs + bne per loop). */
static uint32_t calibration_ticks(void) {
    const uint32_t start = SYST_CVR;
    __asm volatile("mov r0, %0\n1:\n\tsubs r0, r0, #1\n\tbne 1b"
                   : : "r"(CALIBRATION_LOOPS) : "r0", "cc");
    return elapsed_ticks(start);
}

int main(void) {
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0;
    SYST_CSR = 5u;  /* enable, processor clock, no interrupt */
    const uint32_t calibration = calibration_ticks();
    const int mismatches = snn_policy_selftest();
    const int n = snn_policy_selftest_count();
    double action[SNN_N_ACT];
    uint32_t start = SYST_CVR;
    const uint32_t empty = elapsed_ticks(start);
    uint64_t ticks = 0;
#if SNN_SELFTEST_STREAM
    snn_policy_reset();  /* the self-test inputs are one stream: each step on carried state */
#endif
    for (int k = 0; k < n; k++) {
        start = SYST_CVR;
#if SNN_SELFTEST_STREAM
        snn_policy_advance(snn_policy_selftest_input(k), action);
#else
        snn_policy_step(snn_policy_selftest_input(k), action);
#endif
        const uint32_t step_ticks = elapsed_ticks(start) - empty;
        ticks += step_ticks;
        printf("step_ticks %d %lu\n", k, (unsigned long)step_ticks);
    }
    printf("selftest_mismatches %d\n", mismatches);
    printf("steps %d\n", n);
    printf("ticks %lu\n", (unsigned long)ticks);
    printf("calibration_ticks %lu for %lu instructions\n", (unsigned long)calibration,
           (unsigned long)(2u * CALIBRATION_LOOPS + 1u));
    return mismatches != 0;
}
