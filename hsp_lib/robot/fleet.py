"""Several robots behind one RF controller: one port, one :class:`~hsp_lib.robot.link.Channel`, a link per robot.

``Fleet(port, [1, 2, 3])`` opens the port once and a :class:`~hsp_lib.robot.link.RobotLink` per
robot on it (each reads its robot's status: session and last sequence, its own exactly-once
state). Every exchange holds the channel's lock, so the host has one frame on the channel at a
time and the controller's polling (firmware/rfctl/main.c) never has to drop one; robots move at
once all the same: a move is one exchange (tens of milliseconds), the motion seconds.
``fleet[2]`` is robot 2's link (a :class:`~hsp_lib.robot.session.Session` takes it unchanged;
closing it stops that robot and leaves the port open). Threads may drive different robots at
once. No frame to one robot can move another: each carries its robot's id, session and sequence,
and a reply counts only with that id, sequence and the echo of the frame's CRC.

:meth:`Fleet.emergency_stop` sends the broadcast ``X`` (every robot stops and latches; no robot
answers it), then confirms robot by robot from its status: state ``X`` (it executed the
emergency stop) or, for a robot that missed it, a stop of its own whose status shows it not
moving. A robot that cannot be confirmed raises :class:`EStopIncomplete`, naming it: the fleet
never reports a stop it has not seen. After it the fleet refuses moves (and no retry of a move
in flight is sent) until :meth:`Fleet.release`, which stops each robot (releasing its latch).

:func:`configure_id` sets a robot's id in its EEPROM by the two-step configuration command,
addressed by the robot's serial (docs/protocol.md).
"""
from __future__ import annotations

import time
from collections.abc import Iterable

from . import protocol as P
from .link import Channel, LinkError, RobotEStopped, RobotLink, RobotNotResponding


class FleetError(LinkError):
    """A fleet-level failure; ``robot_id`` names the robot where there is one."""


class EStopIncomplete(FleetError):
    """The emergency stop could not be confirmed for every robot: ``unconfirmed`` maps each such
    robot to why, ``confirmed`` each other robot to how (``"X"``: its status showed the emergency
    stop; ``"stop"``: a stop of its own, then its status)."""

    def __init__(self, port: str, unconfirmed: dict, confirmed: dict):
        names = "; ".join(f"robot {r}: {why}" for r, why in unconfirmed.items())
        super().__init__(port, f"emergency stop not confirmed for {len(unconfirmed)} robot(s): {names}",
                         next(iter(unconfirmed)) if len(unconfirmed) == 1 else None)
        self.unconfirmed, self.confirmed = dict(unconfirmed), dict(confirmed)


class FleetMoveError(FleetError):
    """Some robots' moves failed (``errors``: robot -> exception); ``acks`` holds the others'."""

    def __init__(self, port: str, errors: dict, acks: dict):
        super().__init__(port, "; ".join(f"robot {r}: {type(e).__name__}: {e}" for r, e in errors.items()),
                         next(iter(errors)) if len(errors) == 1 else None)
        self.errors, self.acks = dict(errors), dict(acks)


def configure_id(link: RobotLink, serial: int, new_id: int, probe_tries: int = 2) -> P.Frame:
    """Set the id of the robot whose serial is ``serial`` to ``new_id`` (1..254), over ``link``'s
    channel: a prepare (answered from the robot's current id), then, unless that already is
    ``new_id``, a status query to ``new_id`` (``probe_tries`` tries): a robot that answers it holds
    that id already, and two robots of one id would both obey every command to it, so FleetError
    (nothing committed; the prepare lapses). Then the commit, carrying the prepare's CRC; returns
    its ``A``, sent by the robot from its new id. Raises RobotNotResponding when no robot with that
    serial answers, RobotRefused when it refuses (moving: N B). Robots never configured all answer
    ``01`` at once and their replies collide, so the probe cannot see them: give ``01`` last."""
    prep = link.transact("C", P.config_payload(serial, new_id), robot_id=P.BROADCAST)
    assert prep.echo is not None                  # a reply: transact matched it by its echo
    if prep.robot_id != new_id:
        retries = link.retries
        link.retries = max(0, probe_tries - 1)
        try:
            st = link.transact("Q", robot_id=new_id)
        except RobotNotResponding:
            st = None
        finally:
            link.retries = retries
        if st is not None:
            raise FleetError(link.url, f"id {new_id:02X} is taken: a robot already answers it (status "
                                       f"{P.STATES.get(st.status().state, '?')}); robot {serial:08X} keeps id "
                                       f"{prep.robot_id:02X}", new_id)
    ack = link.transact("C", P.config_payload(serial, new_id, prep.echo), robot_id=P.BROADCAST)
    if ack.robot_id != new_id:
        raise FleetError(link.url, f"robot with serial {serial:08X} acknowledged its new id {new_id:02X} from id "
                                   f"{ack.robot_id:02X}", ack.robot_id)
    return ack


class Fleet:
    """Robots ``robot_ids`` behind the RF controller on ``port``; ``link_kw`` go to each RobotLink."""

    def __init__(self, port: str, robot_ids: Iterable[int], *, baudrate: int = 57600, **link_kw):
        ids = list(robot_ids)
        bad = [r for r in ids if not isinstance(r, int) or not 0 <= r <= 0xFE]
        if not ids or bad or len(set(ids)) != len(ids):
            raise ValueError(f"robot_ids must be distinct integers 0..254 (255 is the broadcast id), got {ids!r}")
        self.channel = Channel(port, baudrate)
        self.url = port
        self.links: dict[int, RobotLink] = {}
        self._estop_seq = 0
        try:
            for r in ids:
                self.links[r] = RobotLink(self.channel, r, **link_kw)
        except BaseException:
            self.close(stop=bool(self.links))
            raise

    @property
    def robot_ids(self) -> list[int]:
        return list(self.links)

    def __getitem__(self, robot_id: int) -> RobotLink:
        try:
            return self.links[robot_id]
        except KeyError:
            raise FleetError(self.url, f"robot {robot_id!r} is not in this fleet (robots {self.robot_ids})",
                             robot_id if isinstance(robot_id, int) else None) from None

    @property
    def halted(self) -> bool:
        return self.channel.estop.is_set()

    # ----------------------------------------------------------------------------- moving
    def move(self, robot_id: int, moves, **kw) -> P.Frame:
        """One robot's move (:meth:`RobotLink.move`); refused after an emergency stop."""
        link = self[robot_id]
        self._check_not_halted(robot_id)
        return link.move(moves, **kw)

    def move_all(self, orders: dict) -> dict[int, P.Frame]:
        """Send each robot its move (``orders``: robot -> RobotLink.move keyword arguments, ``moves``
        among them), one exchange after the other; the robots then move at the same time. Returns
        robot -> ``A``; if some failed, FleetMoveError names them (the others' moves stand)."""
        acks, errors = {}, {}
        for r, kw in orders.items():
            try:
                acks[r] = self.move(r, **kw)
            except LinkError as e:
                errors[r] = e
        if errors:
            raise FleetMoveError(self.url, errors, acks)
        return acks

    def status_all(self) -> dict[int, P.Status]:
        return {r: link.status() for r, link in self.links.items()}

    def wait_idle(self, robot_ids: Iterable[int] | None = None, poll_s: float = 0.05,
                  timeout_s: float = 30.0) -> dict[int, P.Status]:
        """Poll the robots in turn until none of them is moving; robot -> its last status."""
        waiting = list(self.links if robot_ids is None else robot_ids)
        for r in waiting:
            self[r]
        out: dict[int, P.Status] = {}
        t_end = time.monotonic() + timeout_s
        while waiting:
            for r in list(waiting):
                st = self.links[r].status()
                if not st.moving:
                    out[r] = st
                    waiting.remove(r)
            if waiting and time.monotonic() > t_end:
                raise RobotNotResponding(self.url, f"robot(s) {waiting} still moving after {timeout_s:.0f} s",
                                         waiting[0] if len(waiting) == 1 else None)
            if waiting:
                time.sleep(poll_s)
        return out

    def _check_not_halted(self, robot_id: int):
        if self.halted:
            raise RobotEStopped(self.url, f"robot {robot_id}: the fleet is emergency-stopped; release() it first",
                                robot_id)

    # ----------------------------------------------------------------------------- stopping
    def emergency_stop(self, repeats: int = 3, gap_s: float = 0.03) -> dict[int, str]:
        """Stop every robot: the broadcast X ``repeats`` times, then each robot confirmed from its
        status. Returns robot -> ``"X"`` or ``"stop"`` (see the module docstring); raises
        EStopIncomplete naming the robots it could not confirm."""
        self.channel.estop.set()
        with self.channel.lock:
            for _ in range(max(1, repeats)):
                self._estop_seq = (self._estop_seq + 1) & 0xFFFF
                self.channel.write(P.estop_frame(self._estop_seq))
                time.sleep(gap_s)
        confirmed, unconfirmed = {}, {}
        for r, link in self.links.items():
            try:
                if link.status().state == "X":
                    confirmed[r] = "X"
                    continue
                link.stop()                       # missed the X: a stop of its own, confirmed by status
                confirmed[r] = "stop"
            except LinkError as e:
                unconfirmed[r] = f"{type(e).__name__}: {e}"
        if unconfirmed:
            raise EStopIncomplete(self.url, unconfirmed, confirmed)
        return confirmed

    def release(self) -> None:
        """After an emergency stop: stop each robot (a stop releases its latch, and is confirmed by
        its status), then accept moves again."""
        for link in self.links.values():
            link.stop()
        self.channel.estop.clear()

    def stop_all(self) -> dict[int, bool]:
        """A stop to each robot; robot -> whether its status then showed it stopped."""
        out = {}
        for r, link in self.links.items():
            try:
                link.stop()
                out[r] = True
            except LinkError:
                out[r] = False
        return out

    def close(self, stop: bool = True) -> dict[int, bool]:
        """Stop each robot (unless ``stop`` is False) and close the port; robot -> known stopped."""
        out = {r: link.close(stop=stop) for r, link in self.links.items()}
        self.channel.close()
        return out

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
