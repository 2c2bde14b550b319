"""
The node's last line of defence: no callback can take it down.

Plain Python (no ROS). Every subscription, timer, guard-condition and parameter callback
of ``shape_node`` is wrapped by one ``CallbackGuard``: an exception the specific checks did
not foresee is counted (``internal_error`` in diagnostics, level ERROR), logged (throttled)
with where it happened, and the node goes on. It is not a substitute for those checks.
"""
import traceback


class CallbackGuard:
    """Count and log what escapes a callback; the callback returns its fallback instead."""

    def __init__(self, log, alive=lambda: True):
        """``log(level, key, text)``: the throttled log; ``alive()``: False once shutting down."""
        self._log = log
        self._alive = alive
        self.count = 0
        self.last = ''          # 'where: Type: message' of the newest one

    def wrap(self, where, callback, fallback=None):
        """Return ``callback`` guarded; on an exception it returns ``fallback(err, *args)``."""

        def guarded(*args):
            try:
                return callback(*args)
            except Exception as err:            # noqa: B902 -- the last line, by design
                self.record(where, err)
                return None if fallback is None else fallback(err, *args)

        guarded.__name__ = getattr(callback, '__name__', where)
        return guarded

    def record(self, where, err):
        """Count and log ``err``, caught in ``where`` (not while shutting down)."""
        if self._alive():
            self.count += 1
            self.last = f'{where}: {type(err).__name__}: {err}'
            frame = traceback.extract_tb(err.__traceback__)[-1]
            self._log('error', 'internal_error',
                      f'internal error in {where} ({type(err).__name__}: {err}, at '
                      f'{frame.filename.rsplit("/", 1)[-1]}:{frame.lineno}); the node goes on '
                      f'[{self.count} so far]')
