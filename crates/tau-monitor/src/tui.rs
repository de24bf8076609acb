//! The live terminal view (ratatui): mode, fault, joints, TCP, contact, force, loop rate, per-phase timing,
//! dropped samples, and keys for the commands. Redraws at about 20 Hz from the newest state; counts the
//! states it missed itself (gaps in the cycle counter) apart from those the daemon dropped.

use std::time::{Duration, Instant};

use anyhow::Result;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Style, Stylize};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Paragraph, Row, Table};
use ratatui::{DefaultTerminal, Frame};
use tau_ipc::command::{CommandRequest, status};
use tau_ipc::state::{PHASE_NAMES, fault_name, mode_name};
use tau_ipc::{CommandClient, Reader, ServiceNames, State, Stats};

const STIFFNESS_STEP: f64 = 0.1;

struct View {
    state: Option<State>,
    stats: Option<Stats>,
    connected: bool,
    publishers: usize,
    last_sample: Option<Instant>,
    missed: u64,
    received: u64,
    stiffness_scale: f64,
    walls: u32,
    message: String,
}

/// Runs the view until `q`.
pub fn run(mut reader: Reader<State>, names: ServiceNames, node: &str) -> Result<()> {
    let mut stats = Reader::<Stats>::new(names.clone(), &format!("{node}-stats"), 4)?;
    let mut commands = CommandClient::new(names, &format!("{node}-cmd"))?;
    let mut terminal = ratatui::init();
    let result = event_loop(&mut terminal, &mut reader, &mut stats, &mut commands);
    ratatui::restore();
    result
}

fn event_loop(
    terminal: &mut DefaultTerminal,
    reader: &mut Reader<State>,
    stats: &mut Reader<Stats>,
    commands: &mut CommandClient,
) -> Result<()> {
    let mut view = View {
        state: None,
        stats: None,
        connected: false,
        publishers: 0,
        last_sample: None,
        missed: 0,
        received: 0,
        stiffness_scale: 1.0,
        walls: 0,
        message: "keys: e enable  d disable  c clear fault  +/- stiffness  a add wall at TCP  m move wall 0 to TCP  x remove last wall  q quit".into(),
    };
    loop {
        view.connected = reader.connect()?;
        let _ = stats.connect()?;
        view.publishers = reader.publishers().unwrap_or(0);
        while let Some(s) = reader.receive()? {
            if let Some(prev) = view.state
                && s.cycle > prev.cycle + 1
            {
                view.missed += s.cycle - prev.cycle - 1;
            }
            view.received += 1;
            view.state = Some(s);
            view.last_sample = Some(Instant::now());
        }
        while let Some(s) = stats.receive()? {
            view.stats = Some(s);
        }
        terminal.draw(|f| draw(f, &view))?;
        if event::poll(Duration::from_millis(50))?
            && let Event::Key(key) = event::read()?
            && key.kind == KeyEventKind::Press
        {
            let tcp = view.state.map_or([0.0; 3], |s| s.tcp_position_m);
            let up = [0.0, 0.0, 1.0];
            let req = match key.code {
                KeyCode::Char('q') | KeyCode::Esc => return Ok(()),
                KeyCode::Char('e') => Some(CommandRequest::set_output(true)),
                KeyCode::Char('d') => Some(CommandRequest::set_output(false)),
                KeyCode::Char('c') => Some(CommandRequest::clear_fault()),
                KeyCode::Char('+') => Some(CommandRequest::set_stiffness(view.stiffness_scale + STIFFNESS_STEP)),
                KeyCode::Char('-') => Some(CommandRequest::set_stiffness(view.stiffness_scale - STIFFNESS_STEP)),
                KeyCode::Char('a') => Some(CommandRequest::add_wall(tcp, up)),
                KeyCode::Char('m') => Some(CommandRequest::move_wall(0, tcp, up)),
                KeyCode::Char('x') => Some(CommandRequest::remove_wall(view.walls.saturating_sub(1))),
                _ => None,
            };
            if let Some(req) = req {
                view.message = match commands.send(req, Duration::from_millis(500)) {
                    Ok(r) => {
                        view.walls = r.walls;
                        match r.status {
                            status::ACCEPTED => {
                                if req.kind == tau_ipc::command::kind::SET_STIFFNESS {
                                    view.stiffness_scale = req.value;
                                }
                                format!("accepted ({} walls)", r.walls)
                            }
                            status::BUSY => format!("busy: {}", r.message()),
                            _ => format!("rejected: {}", r.message()),
                        }
                    }
                    Err(e) => format!("not sent: {e}"),
                };
            }
        }
    }
}

fn fmt3(v: &[f64], scale: f64, digits: usize) -> String {
    v.iter().map(|x| format!("{:>9.*}", digits, x * scale)).collect::<Vec<_>>().join(" ")
}

fn draw(f: &mut Frame, v: &View) {
    let [head, joints, tcp, timing, foot] = Layout::vertical([
        Constraint::Length(5),
        Constraint::Length(9),
        Constraint::Length(8),
        Constraint::Length(12),
        Constraint::Min(3),
    ])
    .areas(f.area());

    let link = match (v.connected, v.publishers, v.last_sample) {
        (false, _, _) => "waiting for the daemon (no state service yet)".to_string().yellow(),
        (true, 0, _) => "daemon away (no publisher) — waiting for it to come back".to_string().yellow(),
        (true, _, Some(t)) if t.elapsed() > Duration::from_millis(500) => {
            format!("no state for {:.1} s", t.elapsed().as_secs_f64()).yellow()
        }
        _ => "connected".to_string().green(),
    };
    let (mode, fault) = match &v.state {
        Some(s) => (
            mode_name(s.mode).unwrap_or("unknown").to_string(),
            if s.fault_cause == 0 {
                "none".to_string()
            } else {
                fault_name(s.fault_cause, s.fault_detail).unwrap_or_default()
            },
        ),
        None => ("–".into(), "–".into()),
    };
    let mode_style =
        if fault != "none" && fault != "–" { Style::new().fg(Color::Red).bold() } else { Style::new().bold() };
    let rate = v.stats.map_or("–".to_string(), |s| format!("{:.1} Hz", s.rate_hz));
    let dropped = v.state.map_or(0, |s| s.ring_dropped);
    f.render_widget(
        Paragraph::new(vec![
            Line::from(vec!["link: ".into(), link]),
            Line::from(vec!["mode: ".into(), Span::styled(mode, mode_style), "   fault: ".into(), Span::styled(fault.clone(), mode_style)]),
            Line::from(format!(
                "cycle {}   loop rate {rate}   overruns {}   dropped: {dropped} by the daemon, {} missed here ({} received)",
                v.state.map_or(0, |s| s.cycle),
                v.state.map_or(0, |s| s.overruns),
                v.missed,
                v.received
            )),
        ])
        .block(Block::bordered().title(" taud ")),
        head,
    );

    let s = v.state.unwrap_or_default();
    let rows = (0..6).map(|j| {
        Row::new(vec![
            format!("{}", j + 1),
            format!("{:>9.4}", s.q_rad[j]),
            format!("{:>9.4}", s.qd_rad_per_s[j]),
            format!("{:>9.4}", s.q_reference_rad[j]),
            format!("{:>8.4}", s.torque_request_nm[j]),
            format!("{:>8.4}", s.torque_nm[j]),
        ])
    });
    f.render_widget(
        Table::new(rows, [3, 10, 12, 12, 12, 10].map(Constraint::Length))
            .header(Row::new(["j", "q (rad)", "q̇ (rad/s)", "q_ref (rad)", "τ req (N·m)", "τ (N·m)"]).bold())
            .block(Block::bordered().title(" joints ")),
        joints,
    );

    f.render_widget(
        Paragraph::new(vec![
            Line::from(format!("position (mm)   {}", fmt3(&s.tcp_position_m, 1e3, 3))),
            Line::from(format!("rpy (deg)       {}", fmt3(&s.tcp_rpy_rad, 180.0 / std::f64::consts::PI, 3))),
            Line::from(format!("velocity (mm/s) {}", fmt3(&s.tcp_velocity_m_per_s, 1e3, 2))),
            Line::from(format!("reference (mm)  {}", fmt3(&s.reference_position_m, 1e3, 3))),
            Line::from(format!(
                "contact {}   penetration {:.3} mm   force (N) {}",
                if s.contact() { "YES" } else { "no" },
                s.penetration_m * 1e3,
                fmt3(&s.force_n, 1.0, 3)
            )),
            Line::from(format!(
                "FK {} iterations, residual {:.2e} m   condition {:.3}   torque scale {:.2}   stiffness scale {:.2}",
                s.fk_iterations, s.fk_residual_m, s.condition, s.torque_scale, v.stiffness_scale
            )),
        ])
        .block(Block::bordered().title(" TCP ")),
        tcp,
    );

    let us = |ns: u32| format!("{:>8.1}", f64::from(ns) / 1e3);
    let stats = v.stats.unwrap_or_default();
    let rows = PHASE_NAMES.iter().enumerate().map(|(i, name)| {
        let p = stats.phases[i];
        Row::new(vec![
            name.to_string(),
            us(s.phase_ns[i]),
            us(p.p50_ns),
            us(p.p99_ns),
            us(p.p999_ns),
            us(p.max_ns),
            p.count.to_string(),
        ])
    });
    f.render_widget(
        Table::new(rows, [8, 10, 10, 10, 10, 10, 8].map(Constraint::Length))
            .header(Row::new(["phase", "now µs", "p50 µs", "p99 µs", "p99.9 µs", "max µs", "n"]).bold())
            .block(Block::bordered().title(format!(" timing (last {:.1} s window) ", stats.window_s))),
        timing,
    );

    f.render_widget(Paragraph::new(v.message.clone()).block(Block::bordered().title(" commands ")), foot);
}
