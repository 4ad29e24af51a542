"""Drive a managed (lifecycle) node's transitions over its services, as ``ros2 lifecycle set`` does.

Used by ``rfpt-run --plant serial|emulator`` (configure → activate → deactivate of the bridge) and
the bridge's tests.
"""
from __future__ import annotations

import time


class LifecycleClient:
    """Drive a managed node's transitions over its ``~/change_state`` service (what
    ``ros2 lifecycle set`` does), from a node that is not spun by an executor.

    A request sent right after the service is discovered can be lost (the server has not matched the
    client's request writer yet; services are volatile), so an unanswered request is checked against
    ``~/get_state`` and sent again.

    The wait for the services is bounded by :attr:`READY_WAIT_S`: after that the requests go out
    anyway. Fast DDS on Jazzy can keep ``service_is_ready()`` false for good although the server
    answers (its graph cache misses an update of the server's participant: ros2/rmw_fastrtps#792;
    once in a fresh-clone CI run, 30 s with the bridge up and its parameter services answering the
    recorder).
    """

    #: How long to wait for ``service_is_ready()`` before sending the requests regardless [s].
    READY_WAIT_S = 3.0

    TRANSITIONS = {'configure': (1, 'inactive'), 'cleanup': (2, 'unconfigured'), 'activate': (3, 'active'),
                   'deactivate': (4, 'inactive')}

    def __init__(self, node, target: str):
        from lifecycle_msgs.srv import ChangeState, GetState

        self._node = node
        self._target = target
        self._srv = ChangeState
        self._get_srv = GetState
        self._client = node.create_client(ChangeState, f'{target}/change_state')
        self._get = node.create_client(GetState, f'{target}/get_state')

    def _call(self, client, request, timeout_s: float):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        future = client.call_async(request)
        executor = SingleThreadedExecutor(context=self._node.context)
        try:
            rclpy.spin_until_future_complete(self._node, future, executor=executor, timeout_sec=timeout_s)
        finally:
            executor.shutdown(timeout_sec=0.5)
        if not future.done():
            client.remove_pending_request(future)
            return None
        return future.result()

    def state(self, timeout_s: float = 2.0) -> str | None:
        """The target's lifecycle state label, or None if it did not answer."""
        res = self._call(self._get, self._get_srv.Request(), timeout_s)
        return None if res is None else res.current_state.label

    def change(self, transition: str, timeout_s: float = 10.0, alive=None) -> None:
        """Request ``transition``; raise RuntimeError if it is refused, fails or times out."""
        transition_id, goal = self.TRANSITIONS[transition]
        deadline = time.monotonic() + timeout_s
        ready_by = min(time.monotonic() + self.READY_WAIT_S, deadline)
        while not (self._client.service_is_ready() and self._get.service_is_ready()):
            if alive is not None and alive.poll() is not None:
                raise RuntimeError(f'{self._target} exited with {alive.returncode} before {transition}')
            if time.monotonic() > ready_by:
                break   # send anyway: an unanswered request is retried until the deadline
            time.sleep(0.02)
        answered = False
        while time.monotonic() < deadline:
            if alive is not None and alive.poll() is not None:
                raise RuntimeError(f'{self._target} exited with {alive.returncode} during {transition}')
            req = self._srv.Request()
            req.transition.id = transition_id
            res = self._call(self._client, req, 2.0)
            if res is not None and res.success:
                return
            state = self.state()
            answered = answered or res is not None or state is not None
            if state == goal:
                return  # an earlier, unanswered request did it
            if res is not None:
                raise RuntimeError(f'{self._target}: {transition} failed in state {state} (see its log)')
        if not answered:
            raise RuntimeError(f'{self._target}: no lifecycle service answered within {timeout_s:g} s')
        raise RuntimeError(f'{self._target}: {transition} not answered within {timeout_s:g} s')
