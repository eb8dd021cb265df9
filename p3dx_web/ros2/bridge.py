"""`Ros2Bridge`: the server's side of the ROS 2 output, a bus listener and the node's keeper.

The node (`node.py`, rclpy) runs in a child process, so DDS and the executor never share
the server's GIL with the link thread, rclpy's signal handlers never replace uvicorn's, and a
crash in native code cannot take down the link that zeroes the robot. The two talk over the
child's stdin/stdout, one JSON object a line:

- server → node: `hello` (accepted configuration), `odom` (the API's odometry message,
  its cached JSON reused), `config` (accepted elsewhere), `diag` (1 Hz), `reply`;
- node → server: `ready`, `twist` (the `ros2` command source), `estop`, `mode`, `config`
  (each with an `id`, answered by a `reply` carrying the firmware's result name).

A node that cannot keep up loses odometry (dropped and counted), never slows the link; a
node that dies releases its velocity source at once.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import shlex
import sys
from dataclasses import asdict
from typing import Any

from pydantic import ValidationError

from p3dx_web.control import actions
from p3dx_web.control.arbiter import ROS2
from p3dx_web.control.controller import CommandRefused, RobotController, consume
from p3dx_web.core import events
from p3dx_web.core.schemas import LedConfig, PidConfig, RobotConfig, config_body
from p3dx_web.core.settings import Settings
from p3dx_web.link.robot_link import LinkClosed, LinkTimeout
from p3dx_web.ros2.environment import INSTALL_HINT, available, node_environment
from p3dx_web.ros2.params import nest
from protocol import Response, Result, result_name

log = logging.getLogger(__name__)
SCHEMAS: dict[str, type[RobotConfig | PidConfig | LedConfig]] = {
    "robot": RobotConfig, "pid": PidConfig, "led": LedConfig}
MAX_BACKLOG = 256 * 1024
"""bytes waiting for the node beyond which odometry is dropped (about 500 messages)."""
DIAGNOSTICS_PERIOD = 1.0
STOP_TIMEOUT = 5.0


def _result(answer: Response) -> dict[str, Any]:
    return {"ok": answer.result == Result.Ok, "result": result_name(int(answer.result))}


class Ros2Bridge:
    """Feeds the node from the bus and carries out what it asks, as source `ros2`."""

    accepts: tuple[type[events.Event], ...] = (events.Odometry, events.ConfigAccepted)

    def __init__(self, controller: RobotController, settings: Settings) -> None:
        self.controller = controller
        self.settings = settings
        self.process: asyncio.subprocess.Process | None = None
        self.ready = asyncio.Event()
        self.node_info: dict[str, Any] = {}
        self.counts = {"odometry_sent": 0, "odometry_dropped": 0, "commands": 0,
                       "commands_refused": 0}
        self._tasks: list[asyncio.Task[Any]] = []
        self._stopped = False

    # ---- lifecycle ----

    async def start(self) -> None:
        """Start the node's process and say hello; RuntimeError without the ros2 extra."""
        if not available():
            raise RuntimeError(INSTALL_HINT)
        args = shlex.split(self.settings.ros2_args)
        self.process = await asyncio.create_subprocess_exec(
            sys.executable, "-m", "p3dx_web.ros2.node", *(["--ros-args", *args] if args else []),
            stdin=asyncio.subprocess.PIPE, stdout=asyncio.subprocess.PIPE,
            env=node_environment(os.environ, self.settings.ros2_domain_id),
            # its own session and process group: the terminal's Ctrl-C is the server's, which
            # stops the node itself (not process_group=0: uvloop, uvicorn's loop, refuses it)
            start_new_session=True,
        )
        self._write({"t": "hello", "config": self._config()})
        self._tasks = [asyncio.create_task(self._read(), name="p3dx-ros2-read"),
                       asyncio.create_task(self._diagnostics(), name="p3dx-ros2-diag")]

    def stop(self) -> None:
        """The bus is done with us: no more events reach the node."""
        self._stopped = True

    async def close(self) -> None:
        """Stop feeding, close the node's stdin (it exits), kill it if it lingers."""
        self.stop()
        process = self.process
        if process is not None and process.returncode is None:
            with contextlib.suppress(Exception):
                assert process.stdin is not None
                process.stdin.close()
            try:
                await asyncio.wait_for(process.wait(), STOP_TIMEOUT)
            except TimeoutError:
                process.kill()
                await process.wait()
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self.controller.release(ROS2)

    # ---- the bus ----

    def on_event(self, event: events.Event) -> None:
        """Odometry and accepted configuration go to the node (never blocking the loop)."""
        if self._stopped:
            return
        if isinstance(event, events.Odometry):
            if not self.ready.is_set():
                return  # no backlog of stale odometry for a node still starting
            if self._write_text('{"t": "odom", "m": ' + event.encoded + "}\n"):
                self.counts["odometry_sent"] += 1
            else:
                self.counts["odometry_dropped"] += 1
        elif isinstance(event, events.ConfigAccepted):
            self._write({"t": "config", "kind": event.kind, "values": event.values})

    def _write(self, message: dict[str, Any]) -> bool:
        return self._write_text(json.dumps(message) + "\n")

    def _write_text(self, text: str) -> bool:
        """Queue text for the node; False (nothing queued) if it is gone or too far behind."""
        stdin = self.process.stdin if self.process is not None else None
        if stdin is None or stdin.transport.is_closing():
            return False
        if stdin.transport.get_write_buffer_size() > MAX_BACKLOG:
            return False
        stdin.write(text.encode())
        return True

    # ---- the node's requests ----

    async def _read(self) -> None:
        assert self.process is not None and self.process.stdout is not None
        try:
            async for line in self.process.stdout:
                try:
                    message = json.loads(line)
                except ValueError:
                    log.warning("ros2 node sent a line that is not JSON: %r", line[:80])
                    continue
                self._dispatch(message)
        finally:
            self.controller.release(ROS2)  # the node is gone: its command ends here
            if not self._stopped:
                log.error("the ROS 2 node exited (code %s); ROS 2 is off until a restart",
                          await self.process.wait())

    def _dispatch(self, message: dict[str, Any]) -> None:
        kind = message.get("t")
        if kind == "twist":
            self._twist(message)
        elif kind == "ready":
            self.node_info = message
            self.ready.set()
        elif kind in ("estop", "mode", "config"):
            task = asyncio.create_task(self._answer(message))
            self._tasks.append(task)
            task.add_done_callback(self._tasks.remove)

    def _twist(self, message: dict[str, Any]) -> None:
        """A Twist from ROS 2 into the arbiter; refused ones (latched, not Run) are counted."""
        self.counts["commands"] += 1
        try:
            consume(self.controller.command(ROS2, float(message["linear"]),
                                            float(message["angular"])))
        except (CommandRefused, LinkClosed, ValueError, KeyError, TypeError):
            self.counts["commands_refused"] += 1

    async def _answer(self, message: dict[str, Any]) -> None:
        """Carry out one call and reply with the firmware's result (or why it never got there)."""
        reply: dict[str, Any] = {"t": "reply", "id": message.get("id")}
        try:
            reply.update(await self._call(message))
        except ValidationError as exc:
            reply.update(ok=False, result="Invalid", detail="; ".join(
                f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors()))
        except CommandRefused as exc:
            reply.update(ok=False, result=Result.Error_Command_NotAvailable.name, detail=str(exc),
                         reason=exc.code)
        except LinkClosed as exc:
            reply.update(ok=False, result="LinkDown", detail=str(exc))
        except LinkTimeout as exc:
            reply.update(ok=False, result="Timeout", detail=str(exc))
        except (KeyError, TypeError, ValueError) as exc:  # a malformed call: nothing was sent
            reply.update(ok=False, result="Invalid", detail=repr(exc))
        self._write(reply)

    async def _call(self, message: dict[str, Any]) -> dict[str, Any]:
        """The reply's ok, result (the firmware's name) and detail, as the REST API decides."""
        kind = message["t"]
        if kind == "estop":
            active = bool(message["active"])
            answer = await self.controller.emergency(active, "ros2")
            if answer is None:  # latched on the server; Emergency_Begin goes out on reconnect
                return {"ok": True, "result": "LinkDown",
                        "detail": "latched on the server; sent when the link returns"}
            reply = _result(answer)
            again = actions.stopped_again(self.controller, active)
            if again is not None:
                reply.update(ok=False, detail=again)
            return reply
        if kind == "mode":
            mode = str(message["mode"])
            changed = await actions.change_mode(self.controller, mode)
            if changed is None:
                return {"ok": True, "result": Result.Ok.name, "detail": actions.already(mode)}
            return _result(changed)
        config = message["kind"]
        body = SCHEMAS[config].model_validate(nest(config, message["values"]))
        return _result(await self.controller.request(body.to_message()))

    # ---- state out ----

    def _config(self) -> dict[str, dict[str, Any]]:
        accepted = self.controller.config
        return config_body(accepted.robot, accepted.pid, accepted.led)

    async def _diagnostics(self) -> None:
        while True:
            await asyncio.sleep(DIAGNOSTICS_PERIOD)
            self._write(self.diagnostics())

    def diagnostics(self) -> dict[str, Any]:
        """Link state, counters, mode and e-stop as one diagnostic status."""
        controller = self.controller
        link = controller.link
        stats = asdict(link.stats)
        estop = controller.emergency_state()
        mode = controller.mode.value
        if not link.connected:
            level, text = "error", f"link down ({link.url})"
        elif stats["stalled"] or not stats["answering"] or estop["active"]:
            level = "warn"
            text = ("board silent (stalled)" if stats["stalled"] else "board not answering"
                    if not stats["answering"] else f"e-stop ({estop['source']})")
        else:
            level, text = "ok", f"connected, {mode}"
        values: dict[str, Any] = {
            "connected": link.connected, "mode": mode, "estop_active": estop["active"],
            "estop_latched": estop["latched"], "estop_source": estop["source"],
            "blocker": blocker.code if (blocker := self.controller.model.blocker()) else "",
            **stats, **self.counts}
        return {"t": "diag", "level": level, "message": text, "hardware_id": link.url,
                "values": values}
