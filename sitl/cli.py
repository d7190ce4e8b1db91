"""`mintraj sitl` (also `python -m sitl`): run a simulated vehicle until SIGINT/SIGTERM."""

from __future__ import annotations

import argparse
import signal
import sys
from typing import Any

from mavio.connection import ConnectionStringError, parse_connection
from mavio.signing import SigningKeyError, load_key, signing_state_path
from sitl.environment import EnvironmentConfig, wind_from
from sitl.runner import AUTOPILOTS, VEHICLES, Sitl, SitlConfig, SitlConfigError


class SitlUsageError(ValueError):
    exit_code = 2


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "sitl", help="run a simulated vehicle that speaks MAVLink like PX4 or ArduPilot",
        description="Run a simulated quadrotor or HeLion helicopter. It sends MAVLink 2 to "
                    "--mavlink and answers whoever talks to it, until SIGINT/SIGTERM.")
    add_arguments(p)
    p.set_defaults(handler=handle)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle", choices=VEHICLES, default="quadrotor")
    p.add_argument("--mavlink", default="udpout://127.0.0.1:14540",
                   help="udpout://HOST:PORT (send to a ground station listening there) or "
                        "udpin://HOST:PORT (listen); default udpout://127.0.0.1:14540")
    p.add_argument("--autopilot", choices=AUTOPILOTS, default="px4")
    p.add_argument("--speed", type=float, default=1.0,
                   help="vehicle clock / wall clock (physics, timers, telemetry rates); 0: "
                        "lockstep, as fast as the setpoints' time_boot_ms allow")
    p.add_argument("--strict-lockstep", action="store_true",
                   help="with --speed 0: the clock moves only as far as the ground station's "
                        "SYSTEM_TIME releases it, never on its own (sitl/runner.py)")
    p.add_argument("--wind-m-s", type=float, default=0.0, help="steady wind speed, m/s")
    p.add_argument("--wind-from-deg", type=float, default=0.0,
                   help="direction the steady wind blows from, deg (0 = north)")
    p.add_argument("--gust-m-s", type=float, default=0.0,
                   help="Dryden gust intensity (RMS of the horizontal gust), m/s")
    p.add_argument("--gps-noise-m", type=float, default=0.0,
                   help="GPS-like position noise (1 sigma), m")
    p.add_argument("--gps-velocity-noise-m-s", type=float, default=0.0)
    p.add_argument("--seed", type=int, default=0, help="seed of gusts and noise")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key file (passphrase, 64 hex digits or 32 bytes); "
                        "unsigned, wrong-key and replayed packets are then rejected; the "
                        "replay timestamps are kept beside it in FILE.timestamps")
    p.add_argument("--log", metavar="TRUTH.MCAP", help="write the ground truth to MCAP")
    p.add_argument("--plan", metavar="PLAN.JSON",
                   help="feed the plan's controls forward (HeLion), aligned with the start "
                        "of the offboard setpoint stream")
    p.add_argument("--test-hooks", action="store_true",
                   help="accept MAV_CMD_USER_1 (31010): teleport by param1..3 m north/east/down")
    p.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")


def config_from_args(args: argparse.Namespace) -> SitlConfig:
    try:
        spec = parse_connection(args.mavlink)
    except ConnectionStringError as err:
        raise SitlUsageError(str(err)) from None
    if spec.scheme not in ("udpin", "udpout"):
        raise SitlUsageError(f"--mavlink: the SITL speaks UDP; expected udpin:// or "
                             f"udpout://, got {args.mavlink!r}")
    key = None
    state_path = None
    if args.signing_key:
        state_path = str(signing_state_path(args.signing_key))
        try:
            key = load_key(args.signing_key)
        except SigningKeyError as err:
            raise SitlUsageError(str(err)) from None
    try:
        env = EnvironmentConfig(wind_ned_m_s=wind_from(args.wind_m_s, args.wind_from_deg),
                                gust_m_s=args.gust_m_s, seed=args.seed,
                                gps_position_sigma_m=args.gps_noise_m,
                                gps_velocity_sigma_m_s=args.gps_velocity_noise_m_s)
        return SitlConfig(vehicle=args.vehicle, mavlink=str(spec), autopilot=args.autopilot,
                          clock_factor=args.speed, environment=env, signing_key=key,
                          log_path=args.log, plan_path=args.plan, test_hooks=args.test_hooks,
                          system_id=args.sysid, signing_state_path=state_path,
                          strict_lockstep=args.strict_lockstep)
    except SitlConfigError:
        raise
    except ValueError as err:
        raise SitlUsageError(str(err)) from None


def handle(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    sim = Sitl(config)

    def stop(signum: int, frame: Any) -> None:
        sim.request_stop()

    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    print(f"sitl: ready {config.vehicle} ({config.autopilot}, sysid {config.system_id}) on "
          f"udp 127.0.0.1:{sim.port}, sending to {config.mavlink}, speed {config.clock_factor:g}"
          f"{' (strict lockstep)' if config.strict_lockstep else ''}"
          f"{' (lockstep)' if config.clock_factor == 0 and not config.strict_lockstep else ''}"
          f"{', signed' if config.signing_key else ''}", file=sys.stderr, flush=True)
    try:
        sim.run()
    finally:
        sim.close()
    c = sim.autopilot.counters
    print(f"sitl: stopped at t = {sim.vehicle.time_s:.1f} s vehicle time; "
          f"{c['datagrams']} datagrams in ({c['bad_data']} bad or unsigned, "
          f"{c['rejected_setpoints']} setpoints rejected); clock slipped "
          f"{sim.stats['lag_resets']:.0f} times ({sim.stats['slipped_s']:.2f} s), largest lag "
          f"{sim.stats['max_lag_s']:.3f} s", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sitl",
                                     description="Run a simulated MAVLink vehicle.")
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        return handle(args)
    except (SitlUsageError, SitlConfigError, OSError) as err:
        if getattr(err, "exit_code", None) is None and not isinstance(err, OSError):
            raise
        print(f"sitl: {err}", file=sys.stderr)
        return 2
