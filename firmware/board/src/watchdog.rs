//! The independent watchdog (IWDG): prescaler and reload for the board's timeout, as embassy-stm32 0.4 computes
//! them, and the timeout's spread over the LSI oscillator's tolerance.
//!
//! The IWDG counts the LSI (32 kHz nominal, 17 to 47 kHz over process, voltage and temperature per the STM32F410
//! datasheet) down from `reload` after dividing it by `4·2^PR`; the loop reloads it once per cycle. If the loop gets
//! stuck, the chip resets; its start-up turns the actuators' torque off before anything else.

/// The LSI frequency embassy computes with.
pub const LSI_NOMINAL_HZ: u32 = 32_000;
/// The LSI's datasheet minimum.
pub const LSI_MIN_HZ: u32 = 17_000;
/// The LSI's datasheet maximum.
pub const LSI_MAX_HZ: u32 = 47_000;

/// The board's watchdog timeout at the nominal LSI: 100 ms, ten cycles at 100 Hz.
pub const TIMEOUT_US: u32 = 100_000;

/// The IWDG's register values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IwdgSetting {
    /// The prescaler, 4..=256.
    pub prescaler: u32,
    /// The PR register (prescaler = 4·2^PR).
    pub pr: u8,
    /// The RLR register, 0..=0xFFF.
    pub reload: u16,
}

const MAX_RELOAD: u32 = 0xFFF;

impl IwdgSetting {
    /// The smallest prescaler whose range holds `timeout_us` at `lsi_hz`, and the reload for it (embassy's
    /// `IndependentWatchdog::new`). `None` if no prescaler reaches that far or the timeout is below one count.
    pub const fn for_timeout(timeout_us: u32, lsi_hz: u32) -> Option<Self> {
        let mut pr = 0u8;
        while pr <= 6 {
            let prescaler = 4u32 << pr;
            let counts = timeout_us as u64 * lsi_hz as u64 / (prescaler as u64 * 1_000_000);
            if counts >= 1 && counts <= MAX_RELOAD as u64 + 1 {
                return Some(Self { prescaler, pr, reload: (counts - 1) as u16 });
            }
            pr += 1;
        }
        None
    }

    /// The timeout this setting gives with the LSI at `lsi_hz`, in µs.
    pub const fn timeout_us(&self, lsi_hz: u32) -> u32 {
        ((self.reload as u64 + 1) * self.prescaler as u64 * 1_000_000 / lsi_hz as u64) as u32
    }
}

/// The board's IWDG setting.
pub const SETTING: IwdgSetting = match IwdgSetting::for_timeout(TIMEOUT_US, LSI_NOMINAL_HZ) {
    Some(s) => s,
    None => panic!("the watchdog timeout is out of the IWDG's range"),
};

/// The shortest the timeout can be (LSI at its maximum): the loop must reload within this.
pub const MIN_TIMEOUT_US: u32 = SETTING.timeout_us(LSI_MAX_HZ);
/// The longest the timeout can be (LSI at its minimum): how long a stuck loop can last.
pub const MAX_TIMEOUT_US: u32 = SETTING.timeout_us(LSI_MIN_HZ);

const _: () = assert!(
    MIN_TIMEOUT_US > 6 * 10_000,
    "even at its shortest the watchdog must span several cycles of the slowest loop (100 Hz)"
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hundred_ms_is_prescaler_4_reload_799() {
        assert_eq!(SETTING, IwdgSetting { prescaler: 4, pr: 0, reload: 799 });
        assert_eq!(SETTING.timeout_us(LSI_NOMINAL_HZ), 100_000);
    }

    #[test]
    fn the_timeout_spread_over_the_lsi_tolerance() {
        // 800 counts of 4 LSI cycles: 68 ms at 47 kHz, 188 ms at 17 kHz.
        assert_eq!((MIN_TIMEOUT_US, MAX_TIMEOUT_US), (68_085, 188_235));
    }

    #[test]
    fn prescalers_follow_embassy() {
        // 512 ms is the most prescaler 4 holds (4096 counts); a hair more needs prescaler 8.
        assert_eq!(IwdgSetting::for_timeout(512_000, 32_000), Some(IwdgSetting { prescaler: 4, pr: 0, reload: 4095 }));
        assert_eq!(IwdgSetting::for_timeout(513_000, 32_000).map(|s| (s.prescaler, s.reload)), Some((8, 2051)));
        // 32.768 s is the IWDG's longest timeout.
        assert_eq!(IwdgSetting::for_timeout(32_768_000, 32_000).map(|s| (s.pr, s.reload)), Some((6, 4095)));
        assert_eq!(IwdgSetting::for_timeout(40_000_000, 32_000), None);
        assert_eq!(IwdgSetting::for_timeout(10, 32_000), None);
    }
}
