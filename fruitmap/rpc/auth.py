"""Bearer-token authentication of every call but health and reflection (fruitmap.rpc.probes).

A call must carry the metadata `authorization: Bearer <token>` with a token of the server's
TokenSet. Both failures are UNAUTHENTICATED, as gRPC's status codes define it (the request has
no valid credentials): reason TOKEN_MISSING when there is no bearer token, TOKEN_REJECTED when
there is one the server does not accept. PERMISSION_DENIED is left for a caller who is known
but not allowed, which a shared-token scheme cannot tell apart. The check runs before the
request is decoded, so an unauthenticated caller costs no decoding and reaches no servicer.
"""

from __future__ import annotations

import grpc

from fruitmap import errors
from fruitmap.rpc.handlers import aborting
from fruitmap.rpc.probes import needs_no_token
from fruitmap.rpc.status import log_rejection, to_rpc_status
from fruitmap.rpc.tokens import TokenSet

_SCHEME = "bearer "


def bearer_token(metadata) -> str | None:
    """The token of the call's `authorization: Bearer` metadata, or None."""
    for key, value in metadata or ():
        is_bearer = isinstance(value, str) and value[: len(_SCHEME)].lower() == _SCHEME
        if key == "authorization" and is_bearer:
            return value[len(_SCHEME) :].strip() or None
    return None


class BearerTokenInterceptor(grpc.ServerInterceptor):
    """Ends calls without an accepted bearer token with UNAUTHENTICATED (see module doc)."""

    def __init__(self, tokens: TokenSet):
        self.tokens = tokens

    def intercept_service(self, continuation, handler_call_details):
        method = handler_call_details.method
        if needs_no_token(method):
            return continuation(handler_call_details)
        token = bearer_token(handler_call_details.invocation_metadata)
        if token is not None and self.tokens.accepts(token):
            return continuation(handler_call_details)
        if token is None:
            error = errors.UnauthenticatedError(
                "this server needs a bearer token (metadata `authorization: Bearer TOKEN`; "
                "fruitmap clients: --token-file or FRUITMAP_TOKEN)",
                reason="TOKEN_MISSING",
            )
        else:
            error = errors.UnauthenticatedError(
                "the bearer token is not one this server accepts", reason="TOKEN_REJECTED"
            )
        # Logged when the call runs (its request id known), within the rate limit that every
        # rejection shares (a client guessing tokens cannot fill the disk); never the token.
        return aborting(
            continuation(handler_call_details),
            to_rpc_status(error),
            before=lambda: log_rejection(method, error),
        )
