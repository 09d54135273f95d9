"""The ``isochron`` command line: plan, sample, list robots and methods.

    isochron plan examples/planar_2dof_line.yaml [--plot plan.png]
    isochron sample examples/ur5_joint.yaml --method cubic_spline --period 0.004 --out q.csv
    isochron robots
    isochron methods
    isochron describe my_robot.urdf [--tool-frame tool0] [--planning-joints a,b] [--held c=0.1]

The server address comes from ``--address`` or ``$ISOCHRON_ADDRESS`` (default
localhost:50051). ``plan`` prints the methods side by side: status, duration, the peak use of
each limit in % (max over the joints of peak / limit; ∞ where the quantity is unbounded, —
where it is not limited; red where a limit breaks, dim where no joint has that limit),
whether every limit holds, the continuity class, whether the waypoints are passed through,
the Cartesian deviation with the knot count, and the solve time.

Exit codes: 0 done, 1 the service refused the call (the error and its field violations are
printed), 2 the request file is malformed, 3 with ``--strict`` when a method failed or broke
a limit.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.table import Table

from isochron_client.client import DEFAULT_ADDRESS, IsochronClient, MethodResult, PlanResult
from isochron_client.errors import IsochronError, RequestError
from isochron_client.request import load_request

app = typer.Typer(
    help="Isochron: every lecture trajectory method beside TOPPRA and Ruckig, each checked "
         "against its limits.",
    no_args_is_help=True,
    add_completion=False,
)

Address = Annotated[str, typer.Option("--address", "-a", envvar="ISOCHRON_ADDRESS",
                                      help="Server address host:port.")]
Timeout = Annotated[float, typer.Option("--timeout", help="Deadline of the call in s.")]
RequestFile = Annotated[Path, typer.Argument(help="YAML request file (see examples/).")]
_PROGRESS_MIN_POINTS = 20_000  # show a progress bar from this many samples on


def _console(stderr: bool = False) -> Console:
    console = Console(stderr=stderr)
    if not console.is_terminal:
        console = Console(stderr=stderr, width=200)
    return console


def _fail(exc: Exception) -> None:
    err = _console(stderr=True)
    if isinstance(exc, RequestError):
        err.print(f"[red]bad request file:[/red] {exc}", markup=True, highlight=False)
        raise typer.Exit(2)
    err.print(f"[red]error:[/red] {exc}", markup=True, highlight=False)
    raise typer.Exit(1)


def _load(request_file: Path, methods: str | None):
    try:
        request = load_request(request_file)
    except RequestError as exc:
        _fail(exc)
    except OSError as exc:
        _fail(RequestError("", f"cannot read {request_file}: {exc}"))
    if methods:
        del request.methods[:]
        request.methods.extend(m.strip() for m in methods.split(",") if m.strip())
    return request


# ---------------------------------------------------------------------- formatting
def format_use(value: float) -> str:
    """A peak/limit ratio as a percentage: "87.5", "∞" (unbounded), "—" (not limited)."""
    if math.isinf(value):
        return "∞"
    if math.isnan(value):
        return "—"
    return f"{100.0 * value:.1f}"


def _styled_use(r: MethodResult, quantity: str) -> str:
    """Peak use of one limit: red when a limit is broken, dim when nothing is limited."""
    value = r.peak_use(quantity)
    text = format_use(value)
    if not any(c.limited for c in r.checks(quantity)):
        return f"[dim]{text}[/dim]"  # e.g. ∞ jerk where no jerk limit was asked for
    if quantity in r.broken_limits:
        return f"[red]{text}[/red]"
    return text


def _mark(flag: bool) -> str:
    return "[green]yes[/green]" if flag else "[red]no[/red]"


def plan_table(plan: PlanResult, title: str = "") -> Table:
    """The side-by-side table of a plan (one row per method)."""
    table = Table(title=title or None, caption=f"request {plan.request_id}"
                  if plan.request_id else None)
    table.add_column("method", no_wrap=True, style="bold")
    table.add_column("status", no_wrap=True)
    table.add_column("duration s", justify="right")
    table.add_column("vel %", justify="right")
    table.add_column("acc %", justify="right")
    table.add_column("jerk %", justify="right")
    table.add_column("limits ok", justify="center")
    table.add_column("continuity", justify="center")
    table.add_column("through wp", justify="center")
    table.add_column("path dev.", justify="right")
    table.add_column("speed dev.", justify="right")
    table.add_column("solve ms", justify="right")
    for r in plan.results:
        table.add_row(*_row(r))
    return table


def _row(r: MethodResult) -> list[str]:
    solve = f"{1e3 * r.solve_time:.1f}"
    if not r.ok:
        status = "[yellow]n/a[/yellow]" if r.status == "NOT_APPLICABLE" else "[red]FAILED[/red]"
        if r.reason and r.reason != "NOT_APPLICABLE":
            status += f" {r.reason}"
        return [r.method, status, "", "", "", "", "", "", "", "", "", solve]
    dev = speed = ""
    if r.cartesian_deviation is not None:
        d = r.cartesian_deviation
        colour = "green" if d.within_tolerance else "red"
        dev = (f"[{colour}]{1e3 * d.max_position_error:.3g} mm / "
               f"{1e3 * d.max_orientation_error:.3g} mrad[/{colour}], {d.knot_count} knots")
        speed = (f"{100 * d.max_speed_deviation:.3g} % "
                 f"({1e3 * d.max_timing_position_error:.3g} mm)")
    return [
        r.method,
        "[green]OK[/green]",
        f"{r.duration:.3f}",
        _styled_use(r, "velocity"),
        _styled_use(r, "acceleration"),
        _styled_use(r, "jerk"),
        _mark(r.limits_ok),
        r.continuity or "—",
        _mark(r.passes_through_waypoints),
        dev,
        speed,
        solve,
    ]


def _format_values(values, unit: str, limit: int = 6) -> str:
    flat = [float(x) for x in values.reshape(-1)]
    text = ", ".join(f"{x:.4g}" for x in flat[:limit])
    if len(flat) > limit:
        text += f", … ({len(flat)} values)"
    if values.ndim > 1:
        text = f"{'x'.join(str(n) for n in values.shape)}: {text}"
    return f"{text} {unit}".strip() if flat else ""


def diagnostics_table(plan: PlanResult) -> Table:
    """The shared diagnostics of a plan, then each method's own."""
    table = Table(title="diagnostics")
    table.add_column("method", no_wrap=True, style="bold")
    table.add_column("name", no_wrap=True)
    table.add_column("values")
    table.add_column("note")
    for d in plan.diagnostics.values():
        table.add_row("(shared)", d.name, _format_values(d.values, d.unit), d.text)
    for r in plan.results:
        for d in r.diagnostics.values():
            table.add_row(r.method, d.name, _format_values(d.values, d.unit), d.text)
    return table


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise typer.BadParameter("expected WIDTHxHEIGHT in pixels, e.g. 1600x1000") from None
    if not (100 <= w <= 10000 and 100 <= h <= 10000):
        raise typer.BadParameter("width and height must be within 100..10000 pixels")
    return w, h


# ---------------------------------------------------------------------- commands
@app.command()
def plan(
    request_file: RequestFile,
    methods: Annotated[str | None, typer.Option(
        "--methods", "-m", help="Comma-separated methods (overrides the file).")] = None,
    plot: Annotated[Path | None, typer.Option(
        "--plot", help="Draw pos/vel/acc/jerk of every method into this PNG.")] = None,
    plot_size: Annotated[str, typer.Option(
        "--plot-size", help="PNG size WIDTHxHEIGHT in pixels.")] = "1600x1000",
    json_out: Annotated[bool, typer.Option(
        "--json", help="Print the PlanResponse as JSON instead of the table.")] = False,
    strict: Annotated[bool, typer.Option(
        "--strict", help="Exit 3 when a method failed or broke a limit.")] = False,
    diagnostics: Annotated[bool, typer.Option(
        "--diagnostics", "-d", help="Also print the shared and per-method diagnostics.")] = False,
    address: Address = DEFAULT_ADDRESS,
    timeout: Timeout = 120.0,
) -> None:
    """Plan a request with every method and print them side by side."""
    size = _parse_size(plot_size) if plot else None
    request = _load(request_file, methods)
    if plot and request.omit_trajectories:
        # checked before the call: the answer would hold nothing to draw
        _fail(RequestError("omit_trajectories", "--plot draws the returned trajectories, but "
                           "the request sets omit_trajectories: true; drop one of the two"))
    try:
        with IsochronClient(address, timeout=timeout) as client:
            result = client.plan(request)
    except IsochronError as exc:
        _fail(exc)
    out = _console()
    if json_out:
        from google.protobuf import json_format

        sys.stdout.write(json_format.MessageToJson(result.proto) + "\n")
    else:
        out.print(plan_table(result, title=str(request_file)))
        for r in result.results:
            if not r.ok:
                out.print(f"[bold]{r.method}[/bold]: {r.reason or r.status}: {r.message}",
                          highlight=False)
        if diagnostics:
            out.print(diagnostics_table(result))
    if plot:
        from isochron_client.plot import plot_plan

        try:
            plot_plan(result, plot, width_px=size[0], height_px=size[1],
                      title=str(request_file))
        except OSError as exc:
            _fail(OSError(f"cannot write the plot {plot}: {exc}"))
        _console(stderr=True).print(f"plot written to {plot}", highlight=False)
    if strict and not all(r.ok and r.limits_ok for r in result.results):
        raise typer.Exit(3)


@app.command()
def sample(
    request_file: RequestFile,
    method: Annotated[str, typer.Option("--method", "-m", help="The method to sample.")],
    period: Annotated[float, typer.Option("--period", help="Sample period in s.")] = 0.004,
    out: Annotated[Path | None, typer.Option(
        "--out", "-o", help="Write the samples as CSV ('-': stdout).")] = None,
    chunk_size: Annotated[int, typer.Option(
        "--chunk-size", help="Points per streamed message (0: the server's default).")] = 0,
    progress: Annotated[bool, typer.Option(
        "--progress/--no-progress", help="Progress bar on long streams.")] = True,
    address: Address = DEFAULT_ADDRESS,
    timeout: Timeout = 120.0,
) -> None:
    """Stream one method's trajectory sampled at a controller period."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    if not (period > 0.0 and math.isfinite(period)):
        raise typer.BadParameter("the period must be positive", param_hint="--period")
    request = _load(request_file, None)
    bar = Progress("[progress.description]{task.description}", BarColumn(),
                   MofNCompleteColumn(), TimeRemainingColumn(),
                   console=_console(stderr=True), transient=True)
    task = None

    def on_chunk(done: int, total: int) -> None:
        nonlocal task
        if not progress or total < _PROGRESS_MIN_POINTS:
            return
        if task is None:
            bar.start()
            task = bar.add_task(f"sampling {method}", total=total)
        bar.update(task, completed=done)

    try:
        with IsochronClient(address, timeout=timeout) as client:
            samples = client.sample(request, method=method, period=period,
                                    chunk_size=chunk_size or None, progress=on_chunk)
    except IsochronError as exc:
        _fail(exc)
    finally:
        bar.stop()
    if out is not None and str(out) == "-":
        samples.to_csv(sys.stdout)
        return
    if out is not None:
        try:
            samples.to_csv(out)
        except OSError as exc:
            _fail(OSError(f"cannot write {out}: {exc}"))
    console = _console()
    duration = float(samples.times[-1]) if len(samples) else 0.0
    console.print(f"{method}: {len(samples)} samples every {1e3 * period:g} ms, "
                  f"t = 0 .. {duration:.6f} s, joints {', '.join(samples.joint_names)}"
                  + (f", written to {out}" if out is not None else ""), highlight=False)


@app.command()
def robots(address: Address = DEFAULT_ADDRESS, timeout: Timeout = 120.0) -> None:
    """List the built-in robots with their joints and default limits."""
    try:
        with IsochronClient(address, timeout=timeout) as client:
            listed = client.robots()
    except IsochronError as exc:
        _fail(exc)
    table = Table(title="built-in robots")
    for name in ("robot", "joint", "lower", "upper", "max vel", "max acc", "max jerk",
                 "tool frame"):
        table.add_column(name, no_wrap=True, justify="left" if name in (
            "robot", "joint", "tool frame") else "right")
    for robot in listed:
        for i, j in enumerate(robot.joints):
            table.add_row(robot.name if i == 0 else "", j.name, f"{j.lower:.4g}",
                          f"{j.upper:.4g}", f"{j.max_velocity:.4g}", f"{j.max_acceleration:.4g}",
                          f"{j.max_jerk:.4g}" if j.max_jerk > 0 else "—",
                          robot.tool_frame if i == 0 else "")
        if not robot.joints:
            table.add_row(robot.name, "", "", "", "", "", "", robot.tool_frame)
    console = _console()
    console.print(table)
    for robot in listed:
        console.print(f"[bold]{robot.name}[/bold]: {robot.description}", highlight=False)


def _parse_held(text: str | None) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in filter(None, (t.strip() for t in (text or "").split(","))):
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            raise typer.BadParameter(f"expected name=value, got {item!r}", param_hint="--held")
    return out


def _limit(jd, attr: str) -> str:
    return f"{getattr(jd, attr):.4g}" if jd.HasField(attr) else "—"


@app.command()
def describe(
    urdf: Annotated[Path | None, typer.Argument(help="URDF file (read here, sent as text).")]
    = None,
    robot: Annotated[str | None, typer.Option("--robot", help="A built-in robot instead.")]
    = None,
    tool_frame: Annotated[str, typer.Option("--tool-frame", help="Tool frame.")] = "",
    planning_joints: Annotated[str, typer.Option(
        "--planning-joints", help="Comma-separated planning joints.")] = "",
    held: Annotated[str, typer.Option("--held", help="Held positions name=value,...")] = "",
    address: Address = DEFAULT_ADDRESS, timeout: Timeout = 120.0,
) -> None:
    """Show what the server builds from a URDF: joints, chains, planning group, warnings."""
    if (urdf is None) == (robot is None):
        raise typer.BadParameter("give a URDF file or --robot NAME (one of them)")
    text = None
    if urdf is not None:
        try:
            text = urdf.read_text()
        except (OSError, UnicodeDecodeError) as exc:
            _console(stderr=True).print(f"[red]cannot read {urdf}: {exc}[/red]")
            raise typer.Exit(2) from None
    joints = [j.strip() for j in planning_joints.split(",") if j.strip()]
    try:
        with IsochronClient(address, timeout=timeout) as client:
            d = client.describe(text, robot=robot, tool_frame=tool_frame,
                                planning_joints=joints, held_positions=_parse_held(held))
    except IsochronError as exc:
        _fail(exc)
    console = _console()
    table = Table(title=f"{d.name}: joints (root link {d.root_link or '?'})")
    for name in ("joint", "type", "lower", "upper", "max vel", "max acc", "max jerk",
                 "mimic of", "parent → child"):
        table.add_column(name, no_wrap=True, justify="right" if name in (
            "lower", "upper", "max vel", "max acc", "max jerk") else "left")
    for j in d.joints:
        limited = j.position_limited
        mimic = (f"{j.mimic_leader} × {j.mimic_multiplier:g} + {j.mimic_offset:g}"
                 if j.mimic_leader else "")
        table.add_row(j.name, j.type, f"{j.lower:.4g}" if limited else "—",
                      f"{j.upper:.4g}" if limited else "—", _limit(j, "max_velocity"),
                      _limit(j, "max_acceleration"), _limit(j, "max_jerk"), mimic,
                      f"{j.parent_link} → {j.child_link}" if j.parent_link else "")
    console.print(table)
    chains = Table(title="chains (a tool frame picks its chain)")
    chains.add_column("tool frame", no_wrap=True, style="bold")
    chains.add_column("planning joints")
    chains.add_column("mimic joints")
    for c in d.chains:
        chains.add_row(c.tool_frame, ", ".join(c.joints) or "—", ", ".join(c.mimic_joints))
    console.print(chains)
    held_text = ", ".join(f"{h.name} = {h.position:g}" + (f" (follows {h.mimic_leader})"
                                                          if h.mimic_leader else "")
                          for h in d.held_joints) or "none"
    for label, value in (("default tool frame", d.default_tool_frame),
                         ("tool frame", d.tool_frame),
                         ("planning joints", ", ".join(d.planning_joints)),
                         ("held", held_text), ("task axes", " ".join(d.task_axes)),
                         ("frames", ", ".join(d.frames))):
        console.print(f"[bold]{label}[/bold]: {value}", highlight=False)
    for w in d.warnings:
        console.print(f"[yellow]warning[/yellow]: {w}", highlight=False)


@app.command()
def methods(address: Address = DEFAULT_ADDRESS, timeout: Timeout = 120.0) -> None:
    """List the planning methods (in the order Plan runs them) with their options."""
    try:
        with IsochronClient(address, timeout=timeout) as client:
            listed = client.methods()
    except IsochronError as exc:
        _fail(exc)
    table = Table(title="methods")
    table.add_column("method", no_wrap=True, style="bold")
    table.add_column("description")
    table.add_column("source")
    table.add_column("options (default, unit)")
    for m in listed:
        options = "\n".join(f"{o.name} = {o.default_value:g} {o.unit}".rstrip()
                            for o in m.options)
        name = m.name + ("\n[dim](on request)[/dim]" if m.on_request else "")
        table.add_row(name, m.description, m.source, options)
    _console().print(table)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    app()
