/* Board configuration of the Nexus 10011 Mecanum kit firmware (ATmega328P, 16 MHz).
 *
 * Wheel index everywhere: 0 FL, 1 FR, 2 RL, 3 RR (thesis wheels 1..4). The vendor's standard
 * pin-out (Arduino pin numbers: PWM, DIR, encoder A, encoder B) and its AVR ports:
 *
 *   FL = vendor wheel1 "upper-left"  (3, 2, 4, 5):     PWM PD3/OC2B, DIR PD2, A PD4 (PCINT20), B PD5 (PCINT21)
 *   FR = vendor wheel4 "upper-right" (10, 7, 18, 19):  PWM PB2/OC1B, DIR PD7, A PC4 (PCINT12), B PC5 (PCINT13)
 *   RL = vendor wheel2 "lower-left"  (11, 12, 14, 15): PWM PB3/OC2A, DIR PB4, A PC0 (PCINT8),  B PC1 (PCINT9)
 *   RR = vendor wheel3 "lower-right" (9, 8, 16, 17):   PWM PB1/OC1A, DIR PB0, A PC2 (PCINT10), B PC3 (PCINT11)
 *
 * The right-side motors are mounted mirrored: the same motor rotation drives them backwards, so
 * their motor and encoder signs are -1. Within one motor the sense is the vendor's: DIR HIGH turns
 * it the way in which encoder B leads A, and that counts up (main.c, encoders). A wheel that runs
 * the wrong way, or counts the wrong way, on a kit: `nexus_bringup` tells which sign to change.
 * Every value can be overridden from the make command line, e.g. make CFLAGS_EXTRA=-DMOTOR_SIGN_FR=1
 */
#ifndef NX_CONFIG_H
#define NX_CONFIG_H

#define FIRMWARE_VERSION_MAJOR 2
#define FIRMWARE_VERSION_MINOR 0
#define FIRMWARE_VERSION_PATCH 0

#ifndef MOTOR_SIGN_FL
#define MOTOR_SIGN_FL 1
#endif
#ifndef MOTOR_SIGN_FR
#define MOTOR_SIGN_FR (-1)
#endif
#ifndef MOTOR_SIGN_RL
#define MOTOR_SIGN_RL 1
#endif
#ifndef MOTOR_SIGN_RR
#define MOTOR_SIGN_RR (-1)
#endif
#ifndef ENCODER_SIGN_FL
#define ENCODER_SIGN_FL 1
#endif
#ifndef ENCODER_SIGN_FR
#define ENCODER_SIGN_FR (-1)
#endif
#ifndef ENCODER_SIGN_RL
#define ENCODER_SIGN_RL 1
#endif
#ifndef ENCODER_SIGN_RR
#define ENCODER_SIGN_RR (-1)
#endif
/* DIR pin level that makes a motor turn in its positive sense (before the signs above). */
#ifndef DIR_POSITIVE_LEVEL
#define DIR_POSITIVE_LEVEL 1
#endif

/* 12 CPR motor encoder x 64:1 gearbox x 4 (both edges of A and B via pin-change interrupts). */
#ifndef COUNTS_PER_TURN
#define COUNTS_PER_TURN 3072u
#endif

#define UART_BAUD 115200ul
#define CONTROL_PERIOD_MS 10u /* speed PID period, as the vendor's library */
#define SPEED_WINDOW 4u       /* measured speed = counts over the last 4 control periods (40 ms) */
/* Runaway guard (main.c runaway_suspect): this many control periods in a row at full duty toward
 * the set point with the error this much above its least value of that run stop all motors. */
#ifndef RUNAWAY_PERIODS
#define RUNAWAY_PERIODS 5u
#endif
#ifndef RUNAWAY_RISE_RAD_S
#define RUNAWAY_RISE_RAD_S 1.0f
#endif

/* Default speed PID gains (duty fraction per rad/s, per rad, per rad/s^2); SET_PID changes them.
 * The kit's motors reach about 13 rad/s at the wheel at full duty (12 V). */
#ifndef PID_KP
#define PID_KP 0.05f
#endif
#ifndef PID_KI
#define PID_KI 1.0f
#endif
#ifndef PID_KD
#define PID_KD 0.0f
#endif

/* The wheel drive as the speed loop knows it (main.c within_current_limit): M = G_u duty - G_e omega
 * at the wheel, the driver limiting |M| to the torque limit. Table 4.2 motors (12 V, 17 W, 120 rpm
 * at the wheel through 64:1): G_u 3.6 N m at full duty and standstill, G_e = G_u / (4 pi rad/s), and
 * the thesis's 0.9 N m. Set them from an identification (mecanum_calibration) when it has run. */
#ifndef MOTOR_STALL_TORQUE_NM
#define MOTOR_STALL_TORQUE_NM 3.6f
#endif
#ifndef MOTOR_DAMPING_NMS
#define MOTOR_DAMPING_NMS 0.2864789f
#endif
#ifndef MOTOR_TORQUE_LIMIT_NM
#define MOTOR_TORQUE_LIMIT_NM 0.9f
#endif

/* The command watchdog's stop (main.c stop_profile_advance): the set points shrink by one common
 * factor with at most this deceleration and jerk on the fastest wheel, in wheel terms. They are
 * kinematics_node's stop_decel 1.0 m/s^2 and stop_jerk 2.0 m/s^3 at the Table 4.2 wheel radius
 * 0.05 m. MOTOR_FULL_DUTY_RAD_S scales a SET_PWM duty to a wheel speed for the same profile. */
#ifndef STOP_DECEL_RAD_S2
#define STOP_DECEL_RAD_S2 20.0f
#endif
#ifndef STOP_JERK_RAD_S3
#define STOP_JERK_RAD_S3 40.0f
#endif
#ifndef MOTOR_FULL_DUTY_RAD_S
#define MOTOR_FULL_DUTY_RAD_S 13.0f
#endif

/* The set-point ramp between two SET_WHEEL_SPEEDS (main.c ramp_command, the law of the host's
 * mecanum_kinematics.setpoint): the set point moves to each new target at the lesser of its step
 * over the command period and the target's mean rate over the last RAMP_WINDOW commands, and at
 * least fast enough to be there RAMP_CATCH_UP_MS later. The period is an average of the commands'
 * arrival intervals (weight RAMP_PERIOD_WEIGHT), a shorter one counted as RAMP_MIN_PERIOD_MS, a
 * longer one than RAMP_MAX_PERIOD_MS (a pause) left out; RAMP_START_PERIOD_MS before any. */
#ifndef RAMP_START_PERIOD_MS
#define RAMP_START_PERIOD_MS 20u
#endif
#ifndef RAMP_MIN_PERIOD_MS
#define RAMP_MIN_PERIOD_MS 5u
#endif
#ifndef RAMP_MAX_PERIOD_MS
#define RAMP_MAX_PERIOD_MS 60u
#endif
#ifndef RAMP_PERIOD_WEIGHT
#define RAMP_PERIOD_WEIGHT 0.03125f /* 1/32 */
#endif
#define RAMP_WINDOW 4u
#ifndef RAMP_CATCH_UP_MS
#define RAMP_CATCH_UP_MS 80u
#endif

/* Battery: the vendor pin-out uses all of PC0..PC5 for encoders, so a Duemilanove has no free
 * ADC input and the battery reads 0 (= not measured). Boards with ADC6/ADC7 (Nano, SMD 328P) can
 * wire a divider there: -DBATTERY_ADC_CHANNEL=6 -DBATTERY_DIVIDER=3.0 */
#ifndef BATTERY_ADC_CHANNEL
#define BATTERY_ADC_CHANNEL (-1)
#endif
#ifndef BATTERY_DIVIDER
#define BATTERY_DIVIDER 3.0f /* battery voltage / ADC pin voltage */
#endif
#ifndef BATTERY_LOW_MV
#define BATTERY_LOW_MV 10500u
#endif

#endif /* NX_CONFIG_H */
