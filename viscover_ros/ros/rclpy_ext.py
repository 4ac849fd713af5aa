"""The gate to rclpy's private code, and what the nodes use through it: the executor, the
deferred services (answered later, from any thread), a node's parameter overrides.

viscover's own executors and its reads of a Node's parameter overrides use rclpy's private
code (all of it in ``ros/executor.py``), written against the versions in TESTED_RCLPY. At import
this module reads the installed rclpy's version (``installed_version``): on a tested version it
imports ros/executor.py and uses it (``LEAN``); on any other version, or with the environment
variable VISCOVER_RCLPY_FALLBACK=1, it never imports it and uses rclpy's public API only:

- the executor is rclpy's SingleThreadedExecutor (MultiThreadedExecutor with threads);
- a deferred service is an async callback awaiting a Future that the node's answer resolves
  (rclpy's executor resumes the waiting coroutine at every turn of its loop: the same answers,
  more CPU while a request waits);
- a node's parameter overrides (--params-file, -p, parameter_overrides) are read from a
  short-lived probe node of the same name that declares them all
  (``automatically_declare_parameters_from_overrides``).

``make_executor`` logs which executor runs. Nodes create a deferred service with
``DeferredService`` and answer with its ``answer``; both paths give the same answers
(test/test_rclpy_gate.py runs a small graph on each).
"""

from importlib import metadata
import os
from pathlib import Path
import xml.etree.ElementTree as ET

import rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

TESTED_RCLPY = ('9.1.2',)  # the rclpy versions ros/executor.py was tested with
FALLBACK_ENV = 'VISCOVER_RCLPY_FALLBACK'  # set to 1: rclpy's own executors and public API
# the distributions that may provide rclpy (the PyPI wheels: rclpy, ros-rclpy, ros-kilted-rclpy)
_DISTRIBUTIONS = ('rclpy', 'ros-rclpy', 'ros-kilted-rclpy')
_PREFIX_LEVELS = 6  # rclpy/ -> site-packages -> pythonX.Y -> lib -> prefix, and some slack


def installed_version():
    """Return the installed rclpy's version ('9.1.2'), or None when nothing says it.

    Read from the package.xml in the share folder of the prefix rclpy was imported from (a
    wheel's venv or /opt/ros/<distro>), else from the metadata of a distribution that provides
    it.
    """
    here = Path(rclpy.__file__).resolve().parent
    for prefix in list(here.parents)[:_PREFIX_LEVELS]:
        xml = prefix / 'share' / 'rclpy' / 'package.xml'
        if xml.is_file():
            try:
                version = ET.parse(xml).getroot().findtext('version')
            except (ET.ParseError, OSError):
                version = None
            if version:
                return version.strip()
    for name in _DISTRIBUTIONS:
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    for name in metadata.packages_distributions().get('rclpy', []):
        try:
            return metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return None


def _choose(version):
    """Return (lean, why): whether to use ros/executor.py with rclpy ``version``, and why."""
    if os.environ.get(FALLBACK_ENV, '') not in ('', '0'):
        return False, f'rclpy {version}, {FALLBACK_ENV} set'
    if version not in TESTED_RCLPY:
        return False, (f'rclpy {version} is not a version viscover was tested with '
                       f'({", ".join(TESTED_RCLPY)})')
    return True, f'rclpy {version}, a tested version'


RCLPY_VERSION = installed_version()
LEAN, WHY = _choose(RCLPY_VERSION)
if LEAN:
    from viscover_ros.ros import executor as _private
else:
    _private = None


def make_executor(threads=None, context=None):
    """Return the executor to spin viscover's nodes with, and log which one it is.

    threads: None for one thread, else the number of threads of a multi-threaded executor.
    Tested rclpy: DeferringExecutor (LeanExecutor) or DeferringMultiThreadedExecutor;
    otherwise rclpy's SingleThreadedExecutor or MultiThreadedExecutor.
    """
    if LEAN:
        executor = (_private.DeferringMultiThreadedExecutor(num_threads=threads, context=context)
                    if threads else _private.DeferringExecutor(context=context))
    else:
        executor = (MultiThreadedExecutor(num_threads=threads, context=context) if threads
                    else SingleThreadedExecutor(context=context))
    log = get_logger('viscover_ros.executor')
    text = f'executor: {type(executor).__name__} ({WHY})'
    (log.info if LEAN else log.warning)(text)
    return executor


def shutdown_executor(executor):
    """Shut ``executor`` down once the callbacks it has handed to its threads are done (see
    executor.drain_pool; rclpy's own shutdown only on an untested rclpy)."""
    if LEAN:
        _private.drain_pool(executor)
    executor.shutdown()


def parameter_overrides(node):
    """Return {name: rclpy Parameter} of every value given for ``node`` (--params-file, -p,
    parameter_overrides), the other nodes' parameters of a flat /** file among them."""
    if LEAN:
        return _private.parameter_overrides(node)
    return _probed_overrides(node)


def _probed_overrides(node):
    """The public way to parameter_overrides: a probe node of ``node``'s name, namespace,
    context and arguments (ViscoverNode keeps them as ``node_options``) declares every override
    and is destroyed. Its parameter events go out under ``node``'s name; it serves nothing."""
    options = getattr(node, 'node_options', {})
    own = list(options.get('parameter_overrides') or [])
    probe = Node(node.get_name(), namespace=node.get_namespace(), context=node.context,
                 cli_args=options.get('cli_args'),
                 use_global_arguments=options.get('use_global_arguments', True),
                 enable_rosout=False, start_parameter_services=False,
                 parameter_overrides=own + [
                     Parameter('start_type_description_service', value=False)],
                 automatically_declare_parameters_from_overrides=True)
    try:
        return {name: probe.get_parameter(name)
                for name in probe.list_parameters([], 0).names}
    finally:
        probe.destroy_node()


class _Call:
    """One request of a deferred service on rclpy's own executor: the Future its coroutine
    awaits."""

    def __init__(self):
        self.future = Future()


class _Sender:
    """What answers.Answers calls to send an answer: rclpy's own send of a Service."""

    def __init__(self, send, srv_name):
        self.send_response = send
        self.srv_name = srv_name


class DeferredService:
    """A service whose requests the node answers later, from any thread, without a coroutine
    holding the executor (on a tested rclpy).

    rclpy answers a service with what its callback returns, so a callback that must wait (a
    next_goal request for an observation still on its way, a view for a robot still driving)
    has to be a coroutine, and rclpy's executor resumes every waiting coroutine at every turn
    of its loop, never sleeping while one waits: a busy loop that took most of the
    controller's CPU with a large team waiting. Here the request is taken from rclpy and the
    node answers once it is ready; nothing is left in the executor meanwhile.

    ``callback(request, call)`` takes a request and returns nothing; the node answers it with
    ``answer(response, call)`` once it can. ``call`` is opaque (rclpy's request header on a
    tested rclpy: its ``source_timestamp`` and ``received_timestamp`` [ns] are DDS's). An
    answer DDS cannot deliver yet is sent again (answers.Answers ``answers``, which may serve
    several services of the node). ``service`` is the rclpy Service.

    On rclpy's own executors (an untested rclpy) the request waits for its answer in a
    coroutine of a reentrant callback group of its own, where ``callback`` runs too: with one
    thread nothing changes, with several ``callback`` may run beside ``callback_group``'s
    other callbacks (viscover's deferred services are served by one thread).
    """

    def __init__(self, node, srv_type, name, callback, answers, *, qos_profile=None,
                 callback_group=None):
        self.lean = LEAN
        self.answers = answers
        self.callback = callback
        options = {'callback_group': callback_group}
        if qos_profile is not None:
            options['qos_profile'] = qos_profile
        if self.lean:
            self.service = node.create_service(srv_type, name, callback, **options)
            self.service.deferred = True  # taken by the Deferring executors (ros/executor.py)
            return
        # the coroutine waiting for the answer holds its callback group until then: a group
        # of its own, so that a waiting request holds nothing the node's other callbacks need
        # (one thread runs one callback at a time all the same)
        options['callback_group'] = ReentrantCallbackGroup()
        self.service = node.create_service(srv_type, name, self._serve, **options)
        # rclpy's executor sends what _serve returns with the service's send_response: through
        # Answers, as on the lean path, so that an answer DDS drops is sent again
        sender = _Sender(self.service.send_response, self.service.srv_name)
        self.service.send_response = lambda response, header: answers.send(
            sender, response, header)

    @property
    def srv_name(self):
        return self.service.srv_name

    async def _serve(self, request, response):
        """rclpy's own executor: wait for the node's answer (a coroutine, resumed at every
        turn of its loop until answer() resolves its Future)."""
        call = _Call()
        self.callback(request, call)
        return await call.future

    def answer(self, response, call):
        """Answer the request ``call``; return True if the answer went out now (False: it
        will be sent again, see answers.Answers)."""
        if self.lean:
            return self.answers.send(self.service, response, call)
        call.future.set_result(response)  # rclpy's executor sends it
        return True
