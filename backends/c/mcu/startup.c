/* Minimal Cortex-M7 start for QEMU's mps2-an500: a vector table at 0x0, a reset handler that
 * enables the FPU (CPACR bits 20-23: CP10 and CP11 full access) before newlib's _start
 * (rdimon: semihosting, so printf reaches QEMU's stdout and exit() its exit code). */
#include <stdint.h>

extern void _start(void);
extern uint32_t _estack;

void Reset_Handler(void);
void Default_Handler(void);

void Default_Handler(void) {
    for (;;) {
    }
}

void Reset_Handler(void) {
    volatile uint32_t *cpacr = (volatile uint32_t *)0xE000ED88;
    *cpacr |= 0xFu << 20;
    __asm volatile("dsb\n\tisb");
    _start();
}

__attribute__((section(".isr_vector"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))&_estack, Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler,
    Default_Handler, 0, Default_Handler, Default_Handler,
};
