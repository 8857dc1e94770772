//! The terminal view (ratatui): the snapshot drawn five times a second, and the recorder's keys.
//!
//! Keys, as in the recorder's own terminal, each with a letter alias because arrow keys arrive as escape sequences
//! that a laggy SSH link can split (the console then sees Esc and two letters):
//!
//! | key | alias | does |
//! |---|---|---|
//! | space | | start an episode, or stop the one recording |
//! | → | `l` | stop the episode |
//! | ← | `h`, `r` | throw the episode away and record it again |
//! | `s` / `f` | | mark it a success / a failure |
//! | `d` | | discard it |
//! | `1` / `2` / `3` | | the robot's mode: attached / teleop / hold |
//! | `0` | | emergency stop: the robot holds until a mode is set again |
//! | `q` | Ctrl-C | quit the console (the recorder and the rig go on) |

use std::sync::mpsc::{Receiver, Sender, channel};
use std::time::Duration;

use dexmouse_net::Shutdown;
use dexmouse_recorder::control::Command;
use dexmouse_recorder::episode::Outcome;
use ratatui::Frame;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Cell, Paragraph, Row, Table};

use crate::live::{Action, Control, SnapshotCell};
use crate::model::{Snapshot, mode_name};

/// The keys, for the footer.
pub const HELP: &str = "space start/stop · → l stop · ← h r re-record · s success · f failure · d discard · \
                        1 attached · 2 teleop · 3 hold · 0 STOP · q quit";

/// How often the view is drawn.
pub const DRAW_EVERY: Duration = Duration::from_millis(200);

/// What a key press asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyAction {
    /// An action on the rig.
    Act(Action),
    /// Quit the console.
    Quit,
}

/// The action of a key, if it has one.
pub fn key_action(code: KeyCode, modifiers: KeyModifiers) -> Option<KeyAction> {
    let episode = |c| Some(KeyAction::Act(Action::Episode(c)));
    let mode = |m: &str| Some(KeyAction::Act(Action::Mode(m.to_owned())));
    match code {
        KeyCode::Char('c') if modifiers.contains(KeyModifiers::CONTROL) => Some(KeyAction::Quit),
        KeyCode::Char(' ') => episode(Command::Toggle),
        KeyCode::Right | KeyCode::Char('l') => episode(Command::Stop),
        KeyCode::Left | KeyCode::Char('h') | KeyCode::Char('r') => episode(Command::Rerecord),
        KeyCode::Char('s') => episode(Command::Mark { outcome: Outcome::Success }),
        KeyCode::Char('f') => episode(Command::Mark { outcome: Outcome::Failure }),
        KeyCode::Char('d') => episode(Command::Discard),
        KeyCode::Char('1') => mode("attached"),
        KeyCode::Char('2') => mode("teleop"),
        KeyCode::Char('3') => mode("hold"),
        KeyCode::Char('0') => Some(KeyAction::Act(Action::Stop)),
        KeyCode::Char('q') => Some(KeyAction::Quit),
        _ => None,
    }
}

/// Runs the terminal view until `q`, Ctrl-C or `shutdown`. Actions run on a thread of their own, so a slow agent
/// never freezes the view; their answers show in the footer.
pub fn run(rig: &str, cell: &SnapshotCell, control: &Control, shutdown: &Shutdown) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let (tx, rx): (Sender<String>, Receiver<String>) = channel();
    let mut last = String::from("ready");
    let result = (|| {
        while !shutdown.is_triggered() {
            while let Ok(answer) = rx.try_recv() {
                last = answer;
            }
            let (_, snapshot) = cell.latest();
            terminal.draw(|f| draw(f, rig, &snapshot, &last))?;
            if !event::poll(DRAW_EVERY)? {
                continue;
            }
            let Event::Key(key) = event::read()? else { continue };
            if key.kind != KeyEventKind::Press {
                continue;
            }
            match key_action(key.code, key.modifiers) {
                Some(KeyAction::Quit) => break,
                Some(KeyAction::Act(action)) => {
                    last = format!("{action:?}: asking ...");
                    let (control, tx) = (control.clone(), tx.clone());
                    std::thread::spawn(move || {
                        let answer = match control.act(&action) {
                            Ok(reply) => format!("{action:?}: {reply}"),
                            Err(e) => format!("{action:?} failed: {e}"),
                        };
                        let _ = tx.send(answer);
                    });
                }
                None => {}
            }
        }
        Ok(())
    })();
    ratatui::restore();
    result
}

fn ms(us: u64) -> String {
    format!("{:.2}", us as f64 / 1e3)
}

/// Draws `s` into `f`: a header (mode, episode), the agents, the streams, the latencies and feedback, the
/// warnings, and a footer with the keys and `last`, the newest action's answer.
pub fn draw(f: &mut Frame, rig: &str, s: &Snapshot, last: &str) {
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let [header, agents, streams, loops, warnings, footer] = Layout::vertical([
        Constraint::Length(3),
        Constraint::Length(s.agents.len() as u16 + 3),
        Constraint::Length(s.streams.len() as u16 + 3),
        Constraint::Length(s.latencies.len() as u16 + 5),
        Constraint::Min(3),
        Constraint::Length(3),
    ])
    .areas(f.area());

    let mode = match &s.mode {
        Some((m, why)) if why.is_empty() => mode_name(*m).to_owned(),
        Some((m, why)) => format!("{} ({why})", mode_name(*m)),
        None => "unknown".to_owned(),
    };
    let recorder = s.recorder.as_ref().map_or("no recorder status".to_owned(), |r| r.line());
    let title = Line::from(vec![
        Span::styled(format!("DEX-Mouse rig {rig}"), bold),
        Span::raw(format!("   mode: {mode}   recorder: {recorder}")),
    ]);
    f.render_widget(Paragraph::new(title).block(Block::bordered()), header);

    let agent_rows = s.agents.iter().map(|a| {
        let (state, color) = match (a.up, a.health_age) {
            (true, _) => ("up", Color::Green),
            (false, Some(_)) => ("stale", Color::Red),
            (false, None) => ("gone", Color::Red),
        };
        Row::new(vec![
            Cell::from(a.agent.clone()),
            Cell::from(state).style(Style::default().fg(color)),
            Cell::from(a.health_age.map_or("-".into(), |d| format!("{:.1}", d.as_secs_f64()))),
            Cell::from(a.link.map_or("-".into(), |l| format!("{l:?}").to_lowercase())),
            Cell::from(a.version.clone().unwrap_or_else(|| "-".into())),
            Cell::from(format!("{:.0}", a.uptime_s)),
            Cell::from(a.clock_offset_ns.map_or("-".into(), |o| format!("{:+.3}", o as f64 / 1e6))),
        ])
    });
    let table = Table::new(
        agent_rows,
        [
            Constraint::Length(16),
            Constraint::Length(6),
            Constraint::Length(9),
            Constraint::Length(7),
            Constraint::Length(9),
            Constraint::Length(9),
            Constraint::Length(12),
        ],
    )
    .header(Row::new(["agent", "state", "health s", "link", "version", "uptime s", "clock ms"]).style(bold))
    .block(Block::bordered().title("agents"));
    f.render_widget(table, agents);

    let stream_rows = s.streams.iter().map(|st| {
        let low = st.nominal_hz.is_some_and(|n| st.rate_hz < crate::model::BELOW_RATE * n);
        Row::new(vec![
            Cell::from(st.stream.clone()),
            Cell::from(format!("{:.1}", st.rate_hz)).style(if low {
                Style::default().fg(Color::Red)
            } else {
                Style::default()
            }),
            Cell::from(st.nominal_hz.map_or("-".into(), |n| format!("{n:.1}"))),
            Cell::from(st.gaps.to_string()),
            Cell::from(st.received.to_string()),
        ])
    });
    let table = Table::new(
        stream_rows,
        [
            Constraint::Length(24),
            Constraint::Length(9),
            Constraint::Length(9),
            Constraint::Length(8),
            Constraint::Length(10),
        ],
    )
    .header(Row::new(["stream", "Hz", "nominal", "gaps", "received"]).style(bold))
    .block(Block::bordered().title("streams"));
    f.render_widget(table, streams);

    let mut lines: Vec<Line> = s
        .latencies
        .iter()
        .map(|l| {
            Line::raw(format!(
                "{:<14} p50 {:>7} ms   p99 {:>7} ms   lowest p99 {:>7} ms   ({})",
                l.what,
                ms(l.p50_us),
                ms(l.p99_us),
                ms(l.lowest_p99_us),
                l.agent
            ))
        })
        .collect();
    lines.push(Line::raw(match &s.feedback {
        Some(fb) => format!(
            "feedback       engaged in {} of {} glove frames (2 s){}{}",
            fb.engaged_frames,
            fb.frames,
            if fb.engaged_now { "; rendering force now" } else { "" },
            if fb.released_now { "; RELEASED (no fresh feedback)" } else { "" }
        ),
        None => "feedback       no glove frames".to_owned(),
    }));
    lines.push(Line::raw(match &s.arm {
        Some(a) => format!(
            "arm            {} {}, tracking {:.1} mrad{}",
            a.arm,
            if a.engaged { "engaged" } else { "clutch open" },
            a.tracking_rad * 1e3,
            if a.fault.is_empty() { String::new() } else { format!(", FAULT: {}", a.fault) }
        ),
        None => "arm            none".to_owned(),
    }));
    f.render_widget(Paragraph::new(lines).block(Block::bordered().title("loops")), loops);

    let warn_lines: Vec<Line> = if s.warnings.is_empty() {
        vec![Line::styled("none", Style::default().fg(Color::Green))]
    } else {
        s.warnings.iter().map(|w| Line::styled(w.to_string(), Style::default().fg(Color::Yellow))).collect()
    };
    f.render_widget(Paragraph::new(warn_lines).block(Block::bordered().title("warnings")), warnings);

    let footer_text = vec![Line::raw(HELP), Line::raw(format!("last: {last}"))];
    f.render_widget(Paragraph::new(footer_text), footer);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::RigModel;
    use dexmouse_protocol::net::{Header, Health, LinkState};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    #[test]
    fn keys_and_their_letter_aliases_ask_the_same() {
        let none = KeyModifiers::NONE;
        assert_eq!(key_action(KeyCode::Right, none), key_action(KeyCode::Char('l'), none));
        assert_eq!(key_action(KeyCode::Left, none), key_action(KeyCode::Char('h'), none));
        assert_eq!(key_action(KeyCode::Char(' '), none), Some(KeyAction::Act(Action::Episode(Command::Toggle))));
        assert_eq!(
            key_action(KeyCode::Char('s'), none),
            Some(KeyAction::Act(Action::Episode(Command::Mark { outcome: Outcome::Success })))
        );
        assert_eq!(key_action(KeyCode::Char('0'), none), Some(KeyAction::Act(Action::Stop)));
        assert_eq!(key_action(KeyCode::Char('c'), KeyModifiers::CONTROL), Some(KeyAction::Quit));
        assert_eq!(key_action(KeyCode::Char('z'), none), None);
    }

    #[test]
    fn the_view_shows_every_agent_its_state_and_the_warnings() {
        let mut m = RigModel::new();
        let health = |agent: &str| Health {
            header: Header::default(),
            agent: agent.into(),
            link: LinkState::Up,
            uptime_s: 3.0,
            counters: vec![],
        };
        m.on_health(Duration::ZERO, &health("edge"));
        m.on_health(Duration::from_secs(3), &health("robot"));
        m.on_version("robot", "0.1.0");
        let s = m.snapshot(Duration::from_secs(3));
        let mut t = Terminal::new(TestBackend::new(110, 30)).unwrap();
        t.draw(|f| draw(f, "lab", &s, "ready")).unwrap();
        let text: Vec<String> =
            (0..30).map(|y| (0..110).map(|x| t.backend().buffer()[(x, y)].symbol().to_owned()).collect()).collect();
        let has = |pattern: &[&str]| text.iter().any(|l| pattern.iter().all(|p| l.contains(p)));
        assert!(has(&["DEX-Mouse rig lab", "mode: unknown"]), "{text:#?}");
        assert!(has(&["edge", "stale"]), "{text:#?}");
        assert!(has(&["robot", "up", "0.1.0"]), "{text:#?}");
        assert!(has(&["edge: no health report for 3.0 s"]), "{text:#?}");
        assert!(has(&["last: ready"]), "{text:#?}");
    }
}
