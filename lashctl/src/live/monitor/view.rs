//! The dashboard's state and its drawing: plain data in, a ratatui frame out — no
//! terminal, no iceoryx2, no clock — so the layout is unit-tested on a `TestBackend`.
//!
//! Layout (designed for 80×24, stretches with the terminal):
//!
//! ```text
//! header:   namespace, tick, loop time, mode, LIVE/PAUSED
//! left:     θr & θl | θd with the nominal ±a band, the estimated flanks and â ± σ |
//!           torque Tm | mode timeline
//! right:    instances (active ▶, standby, warm/cold) | loop rates & counters | events
//! footer:   keys
//! ```

use std::collections::VecDeque;

use lashless::wire::{
    ActuatorSample, CommandReply, CycleSample, EventKind, EventSample, INSTANCE_ACTIVE,
    INSTANCE_BACKLASH, INSTANCE_WARM, SensorSample, decode_name,
};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Chart, Dataset, GraphType, Paragraph};

use crate::live::echo::mode_name;

/// Events kept for the log panel.
const EVENT_LOG: usize = 64;

/// Colour of the estimated flanks and of â in the θd panel's title.
const ESTIMATE: Color = Color::LightGreen;

/// Colours of the three modes, used by the timeline and the header.
fn mode_colour(mode: u8) -> Color {
    match mode {
        0 => Color::Green,
        1 => Color::Yellow,
        2 => Color::Red,
        _ => Color::Gray,
    }
}

/// Text from a peer with its control characters replaced, so a name or an event detail
/// cannot move the cursor or send escape sequences to the terminal.
fn printable(s: &str) -> String {
    s.chars().map(|c| if c.is_control() { '�' } else { c }).collect()
}

/// One controller instance as the supervisor's status lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// `contact` or `backlash`.
    pub slot: &'static str,
    /// Instance name.
    pub name: String,
    /// Law name.
    pub law: &'static str,
    /// Computing in shadow and answering in time (swappable).
    pub warm: bool,
    /// Its output drives the slot.
    pub active: bool,
}

/// The supervisor's status reply, decoded.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Status {
    /// Last completed tick.
    pub tick: u64,
    /// Tick rate over the last second, Hz.
    pub rate_hz: f64,
    /// Supervisor uptime, s.
    pub uptime_s: f64,
    /// Deadline misses the plant reported.
    pub deadline_misses: u64,
    /// Failovers so far.
    pub failovers: u64,
    /// Swaps so far.
    pub swaps: u64,
    /// Known instances.
    pub instances: Vec<Instance>,
}

impl Status {
    /// Decodes a reply (names from a peer that are not UTF-8 show as `?`).
    pub fn from_reply(r: &CommandReply) -> Self {
        let instances = r
            .instances
            .iter()
            .zip(r.instance_flags.iter().zip(&r.instance_law))
            .filter(|(n, _)| n[0] != 0)
            .map(|(n, (f, l))| Instance {
                slot: if f & INSTANCE_BACKLASH != 0 { "backlash" } else { "contact" },
                name: printable(decode_name(n)),
                law: lashless::config::LawKind::name_of(*l),
                warm: f & INSTANCE_WARM != 0,
                active: f & INSTANCE_ACTIVE != 0,
            })
            .collect();
        Self {
            tick: r.tick,
            rate_hz: r.rate_hz,
            uptime_s: r.uptime_s,
            deadline_misses: r.deadline_misses,
            failovers: r.failovers,
            swaps: r.swaps,
            instances,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct AnglePoint {
    t: f64,
    theta_r: f64,
    theta_l: f64,
    theta_d: f64,
    /// θd at the estimated (negative, positive) flank at this tick, rad.
    flank: [f64; 2],
}

#[derive(Debug, Clone, Copy)]
struct DrivePoint {
    tick: u64,
    torque: f64,
    mode: u8,
}

/// Topics whose sample rates are shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Counted {
    /// `sensor`.
    Sensor = 0,
    /// `cycle`.
    Cycle = 1,
    /// `actuator`.
    Actuator = 2,
}

/// Everything the dashboard shows.
#[derive(Debug, Clone)]
pub struct Model {
    /// Loop namespace.
    pub namespace: String,
    /// Seconds of history on the time axis.
    pub window_s: f64,
    /// Charts and timeline frozen (side panels stay live).
    pub paused: bool,
    angles: VecDeque<AnglePoint>,
    drive: VecDeque<DrivePoint>,
    /// Nominal half gap a from the cycle, rad.
    a_nominal: f64,
    /// The newest gap estimate from the cycle: â and its σ, rad.
    a_estimate: (f64, f64),
    /// Control period learnt from the cycle (t/tick), s.
    period_s: f64,
    /// Newest tick seen on any topic.
    tick: Option<u64>,
    /// Newest loop time seen, s.
    t: f64,
    mode: Option<u8>,
    direction: i8,
    deadline_misses: Option<u64>,
    counts: [u64; 3],
    rates: Option<[f64; 3]>,
    events: VecDeque<String>,
    events_total: u64,
    status: Option<Status>,
    status_note: Option<String>,
}

impl Model {
    /// An empty dashboard for `namespace` showing `window_s` seconds.
    pub fn new(namespace: &str, window_s: f64) -> Self {
        Self {
            namespace: namespace.into(),
            window_s,
            paused: false,
            angles: VecDeque::new(),
            drive: VecDeque::new(),
            a_nominal: f64::NAN,
            a_estimate: (f64::NAN, f64::NAN),
            period_s: 1e-3,
            tick: None,
            t: 0.0,
            mode: None,
            direction: 0,
            deadline_misses: None,
            counts: [0; 3],
            rates: None,
            events: VecDeque::new(),
            events_total: 0,
            status: None,
            status_note: None,
        }
    }

    fn saw_tick(&mut self, tick: u64) {
        self.tick = Some(self.tick.map_or(tick, |t| t.max(tick)));
    }

    /// A `sensor` sample: rates and the plant's deadline-miss count.
    pub fn push_sensor(&mut self, s: &SensorSample) {
        self.counts[Counted::Sensor as usize] += 1;
        self.deadline_misses = Some(self.deadline_misses.unwrap_or(0).max(s.deadline_misses));
        self.saw_tick(s.tick);
    }

    /// A `cycle` sample: θr, θl, θd, a, and the gap estimate (â, σ, the flanks).
    pub fn push_cycle(&mut self, c: &CycleSample) {
        self.counts[Counted::Cycle as usize] += 1;
        self.saw_tick(c.tick);
        if c.tick > 0 && c.t.is_finite() && c.t > 0.0 {
            self.period_s = c.t / c.tick as f64;
        }
        if c.a_nominal.is_finite() {
            self.a_nominal = c.a_nominal;
        }
        if self.paused || !c.t.is_finite() {
            return;
        }
        // A restarted loop starts again at tick 0: begin a new history.
        if self.angles.back().is_some_and(|p| c.t < p.t) {
            self.angles.clear();
            self.drive.clear();
        }
        self.t = c.t;
        self.angles.push_back(AnglePoint {
            t: c.t,
            theta_r: c.theta_r,
            theta_l: c.theta_l,
            theta_d: c.theta_d,
            flank: c.flank,
        });
        // Frozen with the charts, so the title always describes the lines drawn.
        self.a_estimate = (c.a_estimate, c.a_sigma);
        let horizon = c.t - self.window_s;
        while self.angles.front().is_some_and(|p| p.t < horizon) {
            self.angles.pop_front();
        }
    }

    /// An `actuator` sample: torque and the mode in force.
    pub fn push_actuator(&mut self, a: &ActuatorSample) {
        self.counts[Counted::Actuator as usize] += 1;
        self.saw_tick(a.tick);
        if self.paused {
            return;
        }
        self.mode = Some(a.mode);
        self.direction = a.direction;
        if self.drive.back().is_some_and(|p| a.tick < p.tick) {
            self.drive.clear();
        }
        self.drive.push_back(DrivePoint { tick: a.tick, torque: a.torque, mode: a.mode });
        let window_ticks = (self.window_s / self.period_s).ceil() as u64;
        while self.drive.front().is_some_and(|p| p.tick.saturating_add(window_ticks) < a.tick) {
            self.drive.pop_front();
        }
    }

    /// An `events` sample, into the log.
    pub fn push_event(&mut self, e: &EventSample) {
        self.events_total += 1;
        let kind = EventKind::from_u32(e.kind).map_or("unknown", |k| k.name());
        self.events.push_front(format!("{} {kind} {}", e.tick, printable(decode_name(&e.detail))));
        self.events.truncate(EVENT_LOG);
    }

    /// The supervisor's status, or why there is none.
    pub fn set_status(&mut self, status: Result<Status, String>) {
        match status {
            Ok(s) => {
                self.status = Some(s);
                self.status_note = None;
            }
            Err(why) => {
                self.status = None;
                self.status_note = Some(why);
            }
        }
    }

    /// Turns the samples counted over the last `dt_s` seconds into rates, Hz.
    pub fn roll_rates(&mut self, dt_s: f64) {
        if dt_s > 0.0 {
            self.rates = Some(self.counts.map(|n| n as f64 / dt_s));
        }
        self.counts = [0; 3];
    }

    /// Newest tick seen (from any topic).
    pub fn tick(&self) -> Option<u64> {
        self.tick
    }
}

/// Reduces a series to ≤ 2 points per column: the smallest and largest value of each
/// column, in time order, so one-tick spikes stay visible and drawing costs no more than
/// the chart's width.
fn decimate(
    points: impl Iterator<Item = (f64, f64)>,
    x: [f64; 2],
    columns: usize,
) -> Vec<(f64, f64)> {
    let columns = columns.max(1);
    let span = (x[1] - x[0]).max(f64::MIN_POSITIVE);
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(2 * columns);
    // The column being filled: its index, its lowest and its highest point.
    type Column = (usize, (f64, f64), (f64, f64));
    let mut current: Option<Column> = None;
    let flush = |out: &mut Vec<(f64, f64)>, c: Option<Column>| {
        if let Some((_, lo, hi)) = c {
            if lo.0 <= hi.0 {
                out.push(lo);
                out.push(hi);
            } else {
                out.push(hi);
                out.push(lo);
            }
        }
    };
    for (t, v) in points {
        if !(t.is_finite() && v.is_finite()) {
            continue;
        }
        let col = (((t - x[0]) / span) * columns as f64).clamp(0.0, (columns - 1) as f64) as usize;
        match &mut current {
            Some((c, lo, hi)) if *c == col => {
                if v < lo.1 {
                    *lo = (t, v);
                }
                if v > hi.1 {
                    *hi = (t, v);
                }
            }
            _ => {
                flush(&mut out, current.take());
                current = Some((col, (t, v), (t, v)));
            }
        }
    }
    flush(&mut out, current);
    out
}

/// Axis bounds around the values (and `extra` levels), padded by 10 %; a flat signal gets
/// ±1 around its value, nothing at all −1..1.
fn bounds<'a>(series: impl IntoIterator<Item = &'a [(f64, f64)]>, extra: &[f64]) -> [f64; 2] {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for &(_, v) in s {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    for &v in extra.iter().filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !(lo.is_finite() && hi.is_finite()) {
        return [-1.0, 1.0];
    }
    if hi - lo < 1e-9 {
        return [lo - 1.0, hi + 1.0];
    }
    let pad = 0.1 * (hi - lo);
    [lo - pad, hi + pad]
}

fn fmt_axis(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-2..1e4).contains(&a) { format!("{v:.0e}") } else { format!("{v:.2}") }
}

fn chart<'a>(title: Line<'a>, datasets: Vec<Dataset<'a>>, x: [f64; 2], y: [f64; 2]) -> Chart<'a> {
    Chart::new(datasets)
        .block(Block::bordered().title(title))
        .x_axis(Axis::default().bounds(x))
        .y_axis(
            Axis::default()
                .bounds(y)
                .labels([fmt_axis(y[0]), fmt_axis(y[1])])
                .style(Style::default().fg(Color::DarkGray)),
        )
        .legend_position(None)
}

/// Width in cells of the plotting area of a [`chart`] drawn in `area` with y bounds `y`
/// (ratatui's layout: the border, the y labels, at most a third of the width, and the
/// axis line; the x axis has no labels).
fn graph_cells(area: Rect, y: [f64; 2]) -> usize {
    let inner = area.width.saturating_sub(2) as usize;
    let labels = fmt_axis(y[0]).chars().count().max(fmt_axis(y[1]).chars().count());
    inner.saturating_sub(labels.min(inner / 3) + 1)
}

/// A horizontal dashed line at `level` over a plot `cells` wide: both Braille dot
/// columns of every other cell (ratatui rounds x to the nearest dot of the 2·cells).
fn dashes(level: f64, x: [f64; 2], cells: usize) -> Vec<(f64, f64)> {
    let last_dot = (2 * cells).saturating_sub(1).max(1) as f64;
    (0..cells)
        .step_by(2)
        .flat_map(|c| [2 * c, 2 * c + 1])
        .map(|dot| (x[0] + dot as f64 / last_dot * (x[1] - x[0]), level))
        .collect()
}

fn series<'a>(data: &'a [(f64, f64)], colour: Color) -> Dataset<'a> {
    Dataset::default()
        .marker(Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::default().fg(colour))
        .data(data)
}

/// `â 0.07998±4e-5`: the gap estimate for the θd panel's title (14–16 columns), or
/// `None` when the loop sends none.
fn estimate_label((a, sigma): (f64, f64)) -> Option<String> {
    if !a.is_finite() {
        return None;
    }
    Some(if sigma.is_finite() { format!("â {a:.5}±{sigma:.0e}") } else { format!("â {a:.5}") })
}

fn swatch(text: &str, colour: Color) -> Span<'static> {
    Span::styled(format!(" {text} "), Style::default().fg(colour))
}

/// Draws the whole dashboard.
pub fn draw(frame: &mut Frame, m: &Model) {
    let [header, body, footer] =
        Layout::vertical([Constraint::Length(1), Constraint::Min(8), Constraint::Length(1)])
            .areas(frame.area());
    draw_header(frame, header, m);
    let [left, right] =
        Layout::horizontal([Constraint::Min(30), Constraint::Length(30)]).areas(body);
    draw_charts(frame, left, m);
    draw_side(frame, right, m);
    frame.render_widget(
        Paragraph::new(Line::from(vec![
            Span::styled(" p", Style::default().add_modifier(Modifier::BOLD)),
            Span::raw("/space pause  "),
            Span::styled("q", Style::default().add_modifier(Modifier::BOLD)),
            Span::raw("/Esc quit  "),
            Span::raw(format!("window {} s  angles rad, torque N·m", m.window_s)),
        ]))
        .style(Style::default().fg(Color::DarkGray)),
        footer,
    );
}

fn draw_header(frame: &mut Frame, area: Rect, m: &Model) {
    let bold = Style::default().add_modifier(Modifier::BOLD);
    let mut spans =
        vec![Span::styled(" lashless ", bold), Span::raw(format!("ns {} ", m.namespace))];
    match m.tick {
        None => {
            spans.push(Span::styled(" waiting for the loop…", Style::default().fg(Color::Yellow)))
        }
        Some(tick) => {
            spans.push(Span::raw(format!(" tick {tick}  t {:.2} s ", m.t)));
            if let Some(mode) = m.mode {
                let dir = match m.direction {
                    1 => " +",
                    -1 => " −",
                    _ => "",
                };
                spans.push(Span::styled(
                    format!(" {}{dir} ", mode_name(mode)),
                    Style::default().fg(Color::Black).bg(mode_colour(mode)),
                ));
            }
        }
    }
    spans.push(if m.paused {
        Span::styled(" PAUSED ", Style::default().fg(Color::Black).bg(Color::Yellow))
    } else {
        Span::styled(" LIVE ", Style::default().fg(Color::Green))
    });
    frame.render_widget(Paragraph::new(Line::from(spans)), area);
}

fn draw_charts(frame: &mut Frame, area: Rect, m: &Model) {
    let [a_angles, a_gap, a_torque, a_mode] = Layout::vertical([
        Constraint::Ratio(1, 3),
        Constraint::Ratio(1, 3),
        Constraint::Ratio(1, 3),
        Constraint::Length(4),
    ])
    .areas(area);
    let t_end = m.angles.back().map_or(m.t, |p| p.t);
    let x = [t_end - m.window_s, t_end];
    // Braille gives two dots per cell; leave out the border and the y labels.
    let columns = 2 * area.width.saturating_sub(10) as usize;

    let theta_r = decimate(m.angles.iter().map(|p| (p.t, p.theta_r)), x, columns);
    let theta_l = decimate(m.angles.iter().map(|p| (p.t, p.theta_l)), x, columns);
    let y = bounds([theta_r.as_slice(), theta_l.as_slice()], &[]);
    let title =
        Line::from(vec![Span::raw("angle"), swatch("θr", Color::White), swatch("θl", Color::Cyan)]);
    frame.render_widget(
        chart(title, vec![series(&theta_r, Color::White), series(&theta_l, Color::Cyan)], x, y),
        a_angles,
    );

    let theta_d = decimate(m.angles.iter().map(|p| (p.t, p.theta_d)), x, columns);
    // The estimated flanks as they moved over the window (δ̂0 ∓ â), against the fixed
    // nominal band: where the estimate settles, and how far from ±a.
    let flanks = [0, 1].map(|i| decimate(m.angles.iter().map(|p| (p.t, p.flank[i])), x, columns));
    let a = m.a_nominal;
    let y = bounds([theta_d.as_slice(), flanks[0].as_slice(), flanks[1].as_slice()], &[a, -a]);
    // Dashed, and drawn after the flanks: at 80×24 this panel is four rows high, so a
    // flank within a few hundredths of ±a shares the band's cells and would hide it (or
    // be hidden); dashed, each keeps every other cell.
    let cells = graph_cells(a_gap, y);
    let band_hi = dashes(a, x, cells);
    let band_lo = dashes(-a, x, cells);
    let mut title = vec![Span::raw("θd = θm − θl"), swatch("θd", Color::Yellow)];
    let mut sets = vec![];
    if a.is_finite() {
        title.push(swatch(&format!("±a {a}"), Color::Red));
    }
    if let Some(text) = estimate_label(m.a_estimate) {
        title.push(swatch(&text, ESTIMATE));
    }
    sets.extend(flanks.iter().map(|f| series(f, ESTIMATE)));
    if a.is_finite() {
        sets.push(series(&band_hi, Color::Red).graph_type(GraphType::Scatter));
        sets.push(series(&band_lo, Color::Red).graph_type(GraphType::Scatter));
    }
    sets.push(series(&theta_d, Color::Yellow));
    frame.render_widget(chart(Line::from(title), sets, x, y), a_gap);

    let period = m.period_s;
    let torque = decimate(m.drive.iter().map(|p| (p.tick as f64 * period, p.torque)), x, columns);
    let y = bounds([torque.as_slice()], &[]);
    let title = Line::from(vec![Span::raw("torque"), swatch("Tm", Color::Magenta)]);
    frame.render_widget(chart(title, vec![series(&torque, Color::Magenta)], x, y), a_torque);

    draw_timeline(frame, a_mode, m, x);
}

/// One row of cells coloured by the mode in force, oldest left, newest right.
fn draw_timeline(frame: &mut Frame, area: Rect, m: &Model, x: [f64; 2]) {
    let block = Block::bordered().title(format!("mode, last {} s", m.window_s));
    let inner = block.inner(area);
    frame.render_widget(block, area);
    let width = inner.width as usize;
    if width == 0 || inner.height == 0 {
        return;
    }
    let mut cells: Vec<Option<u8>> = vec![None; width];
    let span = (x[1] - x[0]).max(f64::MIN_POSITIVE);
    for p in &m.drive {
        let t = p.tick as f64 * m.period_s;
        let col = ((t - x[0]) / span * width as f64).floor();
        if (0.0..width as f64).contains(&col) {
            cells[col as usize] = Some(p.mode);
        } else if col >= width as f64 {
            cells[width - 1] = Some(p.mode);
        }
    }
    let timeline: Vec<Span> = cells
        .iter()
        .map(|c| match c {
            Some(mode) => Span::styled("█", Style::default().fg(mode_colour(*mode))),
            None => Span::raw(" "),
        })
        .collect();
    let legend = Line::from(
        [0u8, 1, 2]
            .iter()
            .flat_map(|&mode| {
                [
                    Span::styled("█", Style::default().fg(mode_colour(mode))),
                    Span::raw(format!(" {}  ", mode_name(mode))),
                ]
            })
            .collect::<Vec<_>>(),
    );
    frame.render_widget(Paragraph::new(vec![Line::from(timeline), legend]), inner);
}

fn draw_side(frame: &mut Frame, area: Rect, m: &Model) {
    let [a_inst, a_loop, a_events] =
        Layout::vertical([Constraint::Length(8), Constraint::Length(6), Constraint::Min(3)])
            .areas(area);

    let mut lines = Vec::new();
    match (&m.status, &m.status_note) {
        (Some(s), _) => {
            for slot in ["contact", "backlash"] {
                lines.push(Line::styled(slot, Style::default().add_modifier(Modifier::BOLD)));
                for i in s.instances.iter().filter(|i| i.slot == slot) {
                    let style = if i.active {
                        Style::default().fg(Color::Green).add_modifier(Modifier::BOLD)
                    } else {
                        Style::default()
                    };
                    let warm = if i.warm { "warm" } else { "cold" };
                    // 2 + 12 + 1 + 8 + 1 + 4 = the 28 columns inside the border, with
                    // room for the longest law name (`adaptive`).
                    let name: String = i.name.chars().take(12).collect();
                    lines.push(Line::from(vec![
                        Span::styled(
                            format!("{}{name:<12} ", if i.active { "▶ " } else { "  " }),
                            style,
                        ),
                        Span::raw(format!("{:<8} ", i.law)),
                        Span::styled(
                            warm,
                            Style::default().fg(if i.warm { Color::Green } else { Color::Red }),
                        ),
                    ]));
                }
            }
        }
        (None, Some(note)) => {
            lines.push(Line::styled(note.clone(), Style::default().fg(Color::Yellow)))
        }
        (None, None) => lines.push(Line::raw("asking the supervisor…")),
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title("instances (▶ active)")),
        a_inst,
    );

    let rate = |r: Option<f64>| r.map_or_else(|| "-".to_string(), |r| format!("{r:.0}"));
    let rates = m.rates.map_or([None; 3], |r| r.map(Some));
    // Both count the plant's misses; the sensor's is the fresher, the status survives a
    // monitor that attached late. Show the larger.
    let misses = match (m.status.as_ref().map(|s| s.deadline_misses), m.deadline_misses) {
        (None, None) => "-".to_string(),
        (a, b) => a.unwrap_or(0).max(b.unwrap_or(0)).to_string(),
    };
    let mut lines = vec![
        Line::raw(format!("sen/cyc/act {}/{}/{}", rate(rates[0]), rate(rates[1]), rate(rates[2]))),
        Line::from(vec![
            Span::raw("deadline misses "),
            Span::styled(
                misses.clone(),
                Style::default().fg(if misses == "0" || misses == "-" {
                    Color::Green
                } else {
                    Color::Red
                }),
            ),
        ]),
    ];
    if let Some(s) = &m.status {
        lines.push(Line::raw(format!("failovers {}  swaps {}", s.failovers, s.swaps)));
        lines.push(Line::raw(format!("sup {:.0} Hz  up {:.0} s", s.rate_hz, s.uptime_s)));
    }
    frame.render_widget(
        Paragraph::new(lines).block(Block::bordered().title("loop, rates in Hz")),
        a_loop,
    );

    let inner_w = a_events.width.saturating_sub(2) as usize;
    let lines: Vec<Line> = m
        .events
        .iter()
        .take(a_events.height.saturating_sub(2) as usize)
        .map(|e| Line::raw(e.chars().take(inner_w).collect::<String>()))
        .collect();
    frame.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(format!("events ({})", m.events_total))),
        a_events,
    );
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use lashless::config::LawKind;
    use lashless::wire::{EventKind, encode_name};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;

    fn buffer(m: &Model) -> ratatui::buffer::Buffer {
        let mut term = Terminal::new(TestBackend::new(80, 24)).unwrap();
        term.draw(|f| draw(f, m)).unwrap();
        term.backend().buffer().clone()
    }

    fn screen(m: &Model) -> Vec<String> {
        let buf = buffer(m);
        (0..buf.area.height)
            .map(|y| (0..buf.area.width).map(|x| buf[(x, y)].symbol().to_string()).collect())
            .collect()
    }

    /// The cells of the left half holding Braille dots drawn in `colour`: (column, row).
    fn dots_in(buf: &ratatui::buffer::Buffer, colour: Color) -> Vec<(u16, u16)> {
        let braille = |s: &str| s.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c));
        (0..buf.area.height)
            .flat_map(|y| (0..50).map(move |x| (x, y)))
            .filter(|&p| buf[p].fg == colour && braille(buf[p].symbol()))
            .collect()
    }

    fn rows(cells: &[(u16, u16)]) -> Vec<u16> {
        let mut rows: Vec<u16> = cells.iter().map(|c| c.1).collect();
        rows.dedup();
        rows
    }

    /// A dashboard fed 2 s of cycles whose estimate puts the flanks at `offset` ± `a`
    /// (nominal a = 0.1).
    fn model_with_estimate(a: f64, offset: f64) -> Model {
        let mut m = Model::new("lab-1", 2.0);
        for k in 0..2000u64 {
            let t = k as f64 * 1e-3;
            m.push_cycle(&CycleSample {
                tick: k,
                t,
                theta_d: 0.03 * (t * 7.0).sin(),
                a_nominal: 0.1,
                a_estimate: a,
                a_sigma: 1e-3,
                flank: [offset - a, offset + a],
                ..Default::default()
            });
        }
        m
    }

    fn running_model() -> Model {
        let mut m = Model::new("lab-1", 2.0);
        for k in 0..3000u64 {
            let t = k as f64 * 1e-3;
            let theta_r = (t * 3.0).sin();
            m.push_cycle(&CycleSample {
                tick: k,
                t,
                theta_r,
                theta_l: theta_r - 0.01,
                theta_d: 0.05 * (t * 7.0).sin(),
                a_nominal: 0.1,
                // An estimate learnt over the run: a smaller gap, offset by 0.002 rad.
                a_estimate: 0.08,
                a_sigma: 4.2e-5,
                flank: [0.002 - 0.08, 0.002 + 0.08],
                ..Default::default()
            });
            m.push_actuator(&ActuatorSample {
                tick: k,
                torque: 2.0 * (t * 3.0).cos(),
                mode: if k % 1000 < 100 { 1 } else { 0 },
                direction: 1,
                ..Default::default()
            });
            m.push_sensor(&SensorSample { tick: k, t, deadline_misses: 3, ..Default::default() });
        }
        m.roll_rates(3.0);
        m.push_event(&EventSample::new(2100, EventKind::ModeChange, 1.0, "contact -> accelerate"));
        m.push_event(&EventSample::new(
            2950,
            EventKind::Swap,
            0.0,
            "contact: contact-a -> contact-b",
        ));
        let mut reply =
            CommandReply { tick: 2999, rate_hz: 1000.0, swaps: 1, ..Default::default() };
        for (i, (name, flags)) in [
            ("contact-a", INSTANCE_WARM),
            ("contact-b", INSTANCE_WARM | INSTANCE_ACTIVE),
            ("backlash-a", INSTANCE_BACKLASH | INSTANCE_WARM | INSTANCE_ACTIVE),
            ("backlash-b", INSTANCE_BACKLASH),
        ]
        .into_iter()
        .enumerate()
        {
            reply.instances[i] = encode_name(name);
            reply.instance_flags[i] = flags;
            let law = match name {
                "backlash-a" => LawKind::Paper,
                "backlash-b" => LawKind::Adaptive,
                _ => LawKind::Linear,
            };
            reply.instance_law[i] = law.code();
        }
        m.set_status(Ok(Status::from_reply(&reply)));
        m
    }

    #[test]
    fn the_dashboard_fits_80_by_24_with_every_panel_and_its_content() {
        let m = running_model();
        let rows = screen(&m);
        let text = rows.join("\n");
        assert!(rows[0].contains("tick 2999") && rows[0].contains("ns lab-1"), "{}", rows[0]);
        assert!(rows[0].contains("contact +") && rows[0].contains("LIVE"), "{}", rows[0]);
        for needle in [
            "angle",
            "θr",
            "θl",
            "θd",
            "±a 0.1",
            "â 0.08000±4e-5",
            "torque",
            "Tm",
            "mode, last 2 s",
            "accelerate",
            "decelerate",
            "instances",
            "▶ contact-b",
            "contact-a",
            "▶ backlash-a",
            "backlash-b   adaptive cold",
            "sen/cyc/act 1000/1000/1000",
            "deadline misses 3",
            "swaps 1",
            "events (2)",
            "2950 swap contact: contact-a",
            "2100 mode contact -> acc",
            "q/Esc quit",
        ] {
            assert!(text.contains(needle), "{needle:?} missing from\n{text}");
        }
        // The mode timeline shows both modes of the last 2 s: accelerate and contact cells.
        let timeline = rows.iter().find(|r| r.contains('█') && !r.contains("contact")).unwrap();
        assert!(timeline.matches('█').count() > 30, "{timeline}");
        // Braille curves were drawn in the chart panels.
        assert!(
            rows[1..18].iter().any(|r| r.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c)))
        );
    }

    #[test]
    fn the_gap_panel_draws_the_estimated_flanks_and_the_nominal_band_both_visible() {
        // Flanks well inside the band (â = 0.05): rows of their own, between the band's.
        let buf = buffer(&model_with_estimate(0.05, 0.0));
        let (red, green) = (dots_in(&buf, Color::Red), dots_in(&buf, ESTIMATE));
        let (band, flanks) = (rows(&red), rows(&green));
        assert_eq!(band.len(), 2, "band rows {band:?}");
        assert_eq!(flanks.len(), 2, "flank rows {flanks:?}");
        assert!(band[0] < flanks[0] && flanks[1] < band[1], "band {band:?}, flanks {flanks:?}");
        // The band is dashed: about every other cell of its rows.
        let per_row = red.iter().filter(|c| c.1 == band[0]).count();
        assert!((15..=25).contains(&per_row), "{per_row} dashes");

        // Flanks near ±a (0.002 ± 0.098) share the band's cells at four rows of height:
        // the dashes leave the flank line every other cell, so both stay visible.
        let buf = buffer(&model_with_estimate(0.098, 0.002));
        let (red, green) = (dots_in(&buf, Color::Red), dots_in(&buf, ESTIMATE));
        assert_eq!(rows(&red).len(), 2, "{red:?}");
        for row in rows(&red) {
            let flank_cells = green.iter().filter(|c| c.1 == row).count();
            assert!(flank_cells >= 15, "row {row}: {flank_cells} flank cells between the dashes");
        }

        // A loop that sends no estimate (NaN) gets neither the lines nor the label.
        let mut m = Model::new("lab-1", 2.0);
        for k in 0..100u64 {
            m.push_cycle(&CycleSample {
                tick: k,
                t: k as f64 * 1e-3,
                a_nominal: 0.1,
                a_estimate: f64::NAN,
                a_sigma: f64::NAN,
                flank: [f64::NAN; 2],
                ..Default::default()
            });
        }
        let buf = buffer(&m);
        assert!(dots_in(&buf, ESTIMATE).is_empty());
        assert!(!screen(&m).join("\n").contains('â'));
    }

    #[test]
    fn pause_freezes_the_charts_but_the_tick_goes_on() {
        let mut m = running_model();
        m.paused = true;
        let before = screen(&m);
        m.push_cycle(&CycleSample {
            tick: 5000,
            t: 5.0,
            theta_r: 9.0,
            a_nominal: 0.1,
            ..Default::default()
        });
        m.push_actuator(&ActuatorSample {
            tick: 5000,
            torque: 50.0,
            mode: 2,
            ..Default::default()
        });
        let after = screen(&m);
        assert!(after[0].contains("PAUSED") && after[0].contains("tick 5000"), "{}", after[0]);
        assert_eq!(before[1..18], after[1..18], "charts unchanged while paused");
    }

    #[test]
    fn an_empty_dashboard_says_it_waits_and_why_there_is_no_status() {
        let mut m = Model::new("nobody", 10.0);
        m.set_status(Err("no supervisor is running".into()));
        let text = screen(&m).join("\n");
        assert!(text.contains("waiting for the loop"), "{text}");
        assert!(text.contains("no supervisor is running"), "{text}");
    }

    #[test]
    fn hostile_peer_values_neither_panic_nor_reach_the_terminal_as_control_codes() {
        let mut m = running_model();
        m.push_cycle(&CycleSample {
            tick: u64::MAX,
            t: f64::NAN,
            theta_d: f64::INFINITY,
            ..Default::default()
        });
        m.push_actuator(&ActuatorSample {
            tick: u64::MAX,
            torque: f64::NAN,
            mode: 200,
            direction: 99,
            ..Default::default()
        });
        m.push_event(&EventSample::new(1, EventKind::Swap, 0.0, "evil\u{1b}[2Jname\n"));
        m.push_event(&EventSample { kind: 1234, ..EventSample::new(2, EventKind::Swap, 0.0, "") });
        let text = screen(&m).join("\n");
        assert!(!text.contains('\u{1b}'), "{text}");
        assert!(text.contains("evil�[2Jname�") && text.contains("2 unknown"), "{text}");
    }

    #[test]
    fn decimation_keeps_a_one_tick_spike_and_at_most_two_points_per_column() {
        let pts: Vec<(f64, f64)> =
            (0..10_000).map(|k| (k as f64, if k == 4321 { 100.0 } else { 0.0 })).collect();
        let d = decimate(pts.into_iter(), [0.0, 10_000.0], 50);
        assert!(d.len() <= 100);
        assert!(d.iter().any(|p| p.1 == 100.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0), "time order kept");
    }
}
