"""Announcements that access has ended, and the listeners that act on them.

Code that takes access away (logout, a password change, a deactivation, an unassignment, a
patient's account link moved) commits the change and then announces it here with
:meth:`RevocationRegistry.announce`; listeners (the live streams' guard,
:mod:`app.auth.stream_guard`; a cache of authenticated tokens) react to the typed events.

The registry lives on ``app.state.revocations`` (created in :func:`app.main.create_app`)::

    registry: RevocationRegistry = app.state.revocations
    registry.add_listener(my_callback)          # my_callback(event: AccessEvent) -> None
    registry.announce(TokensRevoked(frozenset({token_id})))

Listeners are called synchronously, in the order added, on the announcing thread (usually a
request's worker thread, after its commit): a listener must return quickly and never wait
for the event loop. An exception in one listener is logged and does not reach the announcer
or the other listeners. The registry is in-process; carrying the same events between
processes (e.g. through Redis) means publishing what :meth:`announce` gets and calling
:meth:`RevocationRegistry.deliver` with what arrives: listeners do not change.

An announcement is a prompt, not the source of truth: the database is, and listeners that
must not miss one also re-check it (the stream guard does, every few seconds).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TokensRevoked:
    """These bearer tokens (``AuthToken.id``) were revoked (logout)."""

    token_ids: frozenset[int]


@dataclass(frozen=True)
class UserTokensRevoked:
    """Every token of user ``user_id`` was revoked (their password was changed or reset);
    the account stays active."""

    user_id: int


@dataclass(frozen=True)
class UserDeactivated:
    """User ``user_id``'s account was deactivated (its tokens are revoked with it)."""

    user_id: int


@dataclass(frozen=True)
class PatientAccessRemoved:
    """User ``user_id`` may no longer see patient ``patient_id`` (a therapist unassigned, a
    patient account unlinked from the record)."""

    user_id: int
    patient_id: int


@dataclass(frozen=True)
class UserAccessChanged:
    """What user ``user_id`` may see may have changed in a way no other event names (their
    role changed): re-check their access. Their tokens stay valid."""

    user_id: int


AccessEvent = (
    TokensRevoked | UserTokensRevoked | UserDeactivated | PatientAccessRemoved | UserAccessChanged
)
"""Any of the events above (match on the class)."""
Listener = Callable[[AccessEvent], None]


class RevocationRegistry:
    """Who is told when access ends (thread-safe; see the module doc)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._listeners: tuple[Listener, ...] = ()

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(event)`` for every event announced from now on."""
        with self._lock:
            self._listeners = (*self._listeners, listener)

    def remove_listener(self, listener: Listener) -> None:
        """Stop calling ``listener`` (no error if it was not added)."""
        with self._lock:
            self._listeners = tuple(x for x in self._listeners if x != listener)

    def announce(self, *events: AccessEvent) -> None:
        """Tell every listener about ``events``, in order. Call after the change is
        committed. Never raises because of a listener."""
        for event in events:
            self.deliver(event)

    def deliver(self, event: AccessEvent) -> None:
        """Call the listeners with one event (the seam for events from other processes)."""
        for listener in self._listeners:
            try:
                listener(event)
            except Exception:
                log.exception("access revocation listener %r failed on %r", listener, event)
