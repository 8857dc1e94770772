//! The DEX-Mouse glove's firmware on its STM32F410C8.
//!
//! Everything that decides anything is in `dexmouse-firmware-core`, the same code the simulator runs: the control
//! law, the handshake, the feedback timeout, the torque gate, the actuators' protocol, the encoder's status, the
//! loop's schedule and timing. Pins, DMA streams, clocks, baud rates and the watchdog come from `dexmouse-board`,
//! whose tables are tested on the host; `const` assertions below tie this file's choices to them. What is left here
//! is wiring embassy's drivers together:
//!
//! - `main`: clocks, the watchdog, the peripherals, the actuators' start-up, then the control loop on the core's
//!   fixed-rate schedule (the embassy time driver's TIM5 at 1 MHz);
//! - [`host_link`]: the RS-485 link's receive and transmit tasks;
//! - [`servo_bus`]: the XL330s' half-duplex bus as the core's `ServoLink`;
//! - [`encoder`]: the AS5600.
//!
//! # Safety on the glove
//! - The IWDG runs from the first line: a loop that stops reloading it resets the chip, and start-up turns every
//!   actuator's torque off before configuring any of them.
//! - The actuators' torque comes on only after a valid handshake; their Bus Watchdog is armed with it, so they stop
//!   if the firmware stops talking to them.
//! - Without fresh feedback from the host, and in any cycle whose actuator reading failed, no force is rendered.
#![no_std]
#![no_main]

// Must go first: its macros are visible to the modules after it.
#[macro_use]
mod fmt;
mod encoder;
mod host_link;
mod servo_bus;

use dexmouse_board::config::{HOST_BAUD_HZ, LOOP_RATE_HZ, SERVO_BUS_BAUD_HZ, TICK_HZ};
use dexmouse_board::pins::{ENCODER_I2C, HOST_DE, HOST_LINK, Peripheral, SERVO_BUS, pin};
use dexmouse_board::{clocks::CLOCKS, watchdog};
use dexmouse_firmware_core::actuators::{ActuatorConfig, Actuators};
use dexmouse_firmware_core::identity::{device_id_from_uid, firmware_version};
use dexmouse_firmware_core::{ControlConfig, GloveCore, Sensors, no_force_commands};
use dexmouse_protocol::link::GloveMessage;
use embassy_executor::Spawner;
use embassy_stm32::gpio::{Level, Output, Pull, Speed};
use embassy_stm32::i2c::{self, I2c};
use embassy_stm32::time::Hertz;
use embassy_stm32::usart::{self, HalfDuplexReadback, Uart};
use embassy_stm32::wdg::IndependentWatchdog;
use embassy_stm32::{Config, bind_interrupts, peripherals, rcc};
use embassy_time::{Duration, Instant, Timer};
#[cfg(not(feature = "defmt"))]
use panic_halt as _;
use static_cell::ConstStaticCell;
#[cfg(feature = "defmt")]
use {defmt_rtt as _, panic_probe as _};

bind_interrupts!(struct Irqs {
    USART1 => usart::InterruptHandler<peripherals::USART1>;
    USART6 => usart::InterruptHandler<peripherals::USART6>;
    I2C1_EV => i2c::EventInterruptHandler<peripherals::I2C1>;
    I2C1_ER => i2c::ErrorInterruptHandler<peripherals::I2C1>;
});

/// The firmware version reported in the handshake: this crate's.
const FIRMWARE_VERSION: [u8; 3] = match firmware_version(env!("CARGO_PKG_VERSION")) {
    Some(v) => v,
    None => panic!("the crate version must be MAJOR.MINOR.PATCH, each at most 255"),
};

// This file's peripherals and pins are the tables' (dexmouse-board, tested on the host); embassy's traits check
// the DMA streams and alternate functions against the chip at compile time.
const _: () = {
    assert!(matches!(SERVO_BUS.usart, Peripheral::Usart6) && SERVO_BUS.tx.is(pin::PA11));
    assert!(SERVO_BUS.tx_dma.controller == 2 && SERVO_BUS.tx_dma.stream == 6);
    assert!(SERVO_BUS.rx_dma.controller == 2 && SERVO_BUS.rx_dma.stream == 1);
    assert!(matches!(HOST_LINK.usart, Peripheral::Usart1) && HOST_LINK.tx.is(pin::PA9));
    assert!(matches!(HOST_LINK.rx, Some(p) if p.is(pin::PA10)));
    assert!(HOST_LINK.tx_dma.controller == 2 && HOST_LINK.tx_dma.stream == 7);
    assert!(HOST_LINK.rx_dma.controller == 2 && HOST_LINK.rx_dma.stream == 5);
    assert!(HOST_DE.is(pin::PA12));
    assert!(matches!(ENCODER_I2C.i2c, Peripheral::I2c1) && ENCODER_I2C.scl.is(pin::PB6));
    assert!(ENCODER_I2C.sda.is(pin::PB7));
    assert!(ENCODER_I2C.tx_dma.controller == 1 && ENCODER_I2C.tx_dma.stream == 1);
    assert!(ENCODER_I2C.rx_dma.controller == 1 && ENCODER_I2C.rx_dma.stream == 0);
    // The clock tree `clock_config` builds, and embassy-time's tick.
    assert!(CLOCKS.source_hz == 16_000_000 && CLOCKS.pllm == 8 && CLOCKS.plln == 100 && CLOCKS.pllp == 2);
    assert!(CLOCKS.ahb_div == 1 && CLOCKS.apb1_div == 2 && CLOCKS.apb2_div == 1);
    assert!(embassy_time::TICK_HZ == TICK_HZ as u64);
};

/// HSI 16 MHz / 8 × 100 / 2 = 100 MHz; AHB 100 MHz, APB1 50 MHz, APB2 100 MHz ([`dexmouse_board::clocks`]).
fn clock_config() -> Config {
    let mut config = Config::default();
    config.rcc.hsi = true;
    config.rcc.hse = None;
    config.rcc.pll_src = rcc::PllSource::HSI;
    config.rcc.pll = Some(rcc::Pll {
        prediv: rcc::PllPreDiv::DIV8,
        mul: rcc::PllMul::MUL100,
        divp: Some(rcc::PllPDiv::DIV2),
        divq: None,
        divr: None,
    });
    config.rcc.sys = rcc::Sysclk::PLL1_P;
    config.rcc.ahb_pre = rcc::AHBPrescaler::DIV1;
    config.rcc.apb1_pre = rcc::APBPrescaler::DIV2;
    config.rcc.apb2_pre = rcc::APBPrescaler::DIV1;
    config
}

fn now_us() -> u64 {
    Instant::now().as_micros()
}

#[embassy_executor::main]
async fn main(spawner: Spawner) {
    let p = embassy_stm32::init(clock_config());

    // From here on, a firmware that stops reloading the watchdog resets.
    let mut wdg = IndependentWatchdog::new(p.IWDG, watchdog::TIMEOUT_US);
    wdg.unleash();

    let device_id = device_id_from_uid(embassy_stm32::uid::uid());
    info!("DEX-Mouse glove {=u32:#x}, firmware {}, {} Hz", device_id, FIRMWARE_VERSION, LOOP_RATE_HZ);

    // The host link: USART1 PA9/PA10 by DMA, DE on PA12. While the transceiver drives the bus (DE high, /RE tied
    // to it) its RO output floats: the pull-up keeps RX idle instead of receiving noise.
    let mut host_config = usart::Config::default();
    host_config.baudrate = HOST_BAUD_HZ;
    host_config.rx_pull = Pull::Up;
    let Ok(host) = Uart::new(p.USART1, p.PA10, p.PA9, Irqs, p.DMA2_CH7, p.DMA2_CH5, host_config) else {
        panic!("USART1 cannot make the host link's baud rate");
    };
    let (host_tx, host_rx) = host.split();
    static HOST_RX_DMA: ConstStaticCell<[u8; 512]> = ConstStaticCell::new([0; 512]);
    let host_rx = host_rx.into_ring_buffered(HOST_RX_DMA.take());
    let de = Output::new(p.PA12, Level::Low, Speed::VeryHigh);
    spawner.must_spawn(host_link::rx_task(host_rx));
    spawner.must_spawn(host_link::tx_task(host_tx, de));

    // The servo bus: USART6 single wire on PA11 by DMA. Open drain, as RM0401 asks for single-wire mode, so the
    // pin never fights a servo's reply; the board's 1 kΩ pull-up to 3.3 V keeps the 250 ns bits' edges sharp.
    let mut servo_config = usart::Config::default();
    servo_config.baudrate = SERVO_BUS_BAUD_HZ;
    servo_config.tx_config = usart::OutputConfig::OpenDrain;
    let Ok(servo) = Uart::new_half_duplex(
        p.USART6,
        p.PA11,
        Irqs,
        p.DMA2_CH6,
        p.DMA2_CH1,
        servo_config,
        HalfDuplexReadback::Readback,
    ) else {
        panic!("USART6 cannot make 4 Mbit/s");
    };
    let (servo_tx, servo_rx) = servo.split();
    static SERVO_RX_DMA: ConstStaticCell<[u8; 256]> = ConstStaticCell::new([0; 256]);
    let servo_rx = servo_rx.into_ring_buffered(SERVO_RX_DMA.take());
    let actuator_config = ActuatorConfig { baud_bps: SERVO_BUS_BAUD_HZ, ..ActuatorConfig::default() };
    let mut actuators = Actuators::new(servo_bus::ServoBus::new(servo_tx, servo_rx), actuator_config);

    // The encoder: I2C1 PB6/PB7 at 400 kHz by DMA (external pull-ups on the board).
    let mut i2c_config = i2c::Config::default();
    i2c_config.frequency = Hertz(dexmouse_firmware_core::encoder::I2C_FREQUENCY_HZ);
    let i2c = I2c::new(p.I2C1, p.PB6, p.PB7, Irqs, p.DMA1_CH1, p.DMA1_CH0, i2c_config);
    let mut encoder = encoder::Encoder::new(i2c);

    let control = ControlConfig { loop_rate_hz: LOOP_RATE_HZ, ..ControlConfig::default() };
    let Ok(mut core) = GloveCore::new(device_id, FIRMWARE_VERSION, control) else {
        panic!("the control configuration is invalid");
    };

    // Start-up: every torque off, then every actuator configured. Without all five the glove cannot run: keep
    // trying (the host sees a silent glove and keeps repeating its handshake).
    loop {
        wdg.pet();
        match actuators.configure().await {
            Ok(()) => break,
            Err(e) => {
                warn!("configuring the actuators: {}; retrying", dbg_fmt!(e));
                Timer::after(Duration::from_millis(50)).await;
            }
        }
    }
    info!("actuators configured; waiting for the host's handshake");

    let mut sensors = Sensors::default();
    let mut bus_errors: u32 = 0;
    let mut deadline = Instant::now();
    loop {
        Timer::at(deadline).await;
        let start_us = now_us();
        while let Ok((at_us, msg)) = host_link::RECEIVED.try_receive() {
            if let Some(reply) = core.on_host_message(at_us, msg) {
                if let GloveMessage::Hello(_) = reply {
                    info!("host connected");
                }
                host_link::send(&reply);
            }
        }

        let read_ok = match actuators.read().await {
            Ok(readings) => {
                for (i, r) in readings.iter().enumerate() {
                    sensors.position_ticks[i] = r.position_ticks;
                    sensors.current_ma[i] = r.current_ma;
                }
                true
            }
            Err(e) => {
                bus_errors = bus_errors.wrapping_add(1);
                warn!("reading the actuators: {} ({} so far)", dbg_fmt!(e), bus_errors);
                false
            }
        };
        let (status, angle) = encoder.read().await;
        sensors.thumb_encoder = status;
        if let Some(raw) = angle {
            sensors.thumb_abduction_raw_ticks = raw;
        }

        let mut out = core.step(start_us, &sensors);
        if !read_ok {
            out.commands = no_force_commands(&sensors.position_ticks);
        }
        if let Err(e) = actuators.set_torque(out.torque_enabled, start_us).await {
            warn!("switching the torque: {}", dbg_fmt!(e));
        }
        if let Err(e) = actuators.write_commands(&out.commands).await {
            warn!("writing the commands: {}", dbg_fmt!(e));
        }
        if let Some(state) = out.state {
            host_link::send(&GloveMessage::State(state));
        }

        wdg.pet();
        deadline = Instant::from_micros(core.finish_cycle(now_us()));
    }
}
