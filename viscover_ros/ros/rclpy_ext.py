"""Executors that answer a service later (a deferred service): the service's request is taken
from rclpy and answered by the node once it is ready, instead of by a callback that waits.
"""


from rclpy.exceptions import InvalidHandle
from rclpy.executors import MultiThreadedExecutor

from viscover_ros.ros.executor import LeanExecutor


class _Deferring:
    """An executor whose services marked ``deferred`` are answered later.

    rclpy answers a service with what its callback returns, so a callback that must wait (a
    next_goal request for an observation still on its way) has to be a coroutine; but rclpy's
    executor resumes every waiting coroutine at every turn of its loop, never sleeping while one
    waits: a busy loop that took 57 % of the controller's CPU with 64 robots waiting. The
    callback of a service whose ``deferred`` attribute is True is called with (request, header)
    instead, returns nothing, and answers when it can with ``service.send_response(response,
    header)``; nothing is left in the executor meanwhile.
    """

    def _take_service(self, srv):
        if not getattr(srv, 'deferred', False):
            return super()._take_service(srv)
        try:
            with srv.handle:
                request, header = srv.handle.service_take_request(srv.srv_type.Request)
        except InvalidHandle:  # destroyed meanwhile: nothing to answer
            return None

        async def _execute():
            if header is not None:
                srv.callback(request, header)
        return _execute


class DeferringExecutor(_Deferring, LeanExecutor):
    """LeanExecutor (rclpy's SingleThreadedExecutor, cheaper per wake-up) with deferred
    services (see _Deferring)."""


class DeferringMultiThreadedExecutor(_Deferring, MultiThreadedExecutor):
    """MultiThreadedExecutor with deferred services (see _Deferring)."""
