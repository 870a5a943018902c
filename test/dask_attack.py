"""An outside process that tries to run code on every server of a dask cluster
(test_sweep_security).

``python dask_attack.py MARKER PEMS SCHEDULER [SERVER ...]``: the scheduler is asked to run a task
(a client), every other server (workers, nannies) to run a function (their ``run`` handler), each
once over plain TCP and once over TLS with the certificate in ``PEMS`` (a JSON file of PEM text
``{"ca", "cert", "key"}``; empty: a key and self-signed certificate made here). The TLS side
accepts any server's certificate, so only the server decides. The code appends ``ran`` to
``MARKER`` where it runs. One JSON line per attempt: what, address, result, error."""
import asyncio
import json
import ssl
import sys

from distributed import Client
from distributed.core import rpc
from distributed.protocol.pickle import dumps
from distributed.security import Security

MARKER, PEMS, SCHEDULER, *SERVERS = sys.argv[1:]
TIMEOUT_S = 20


def payload() -> str:
    with open(MARKER, "a") as f:
        f.write("ran\n")
    return "ran"


class Trusting(Security):
    """Presents its certificate and accepts any server's."""

    def get_connection_args(self, role):
        args = super().get_connection_args(role)
        args["ssl_context"].verify_mode = ssl.CERT_NONE
        return args


def security() -> Trusting:
    if not PEMS:
        return Trusting.temporary()
    with open(PEMS) as f:
        p = json.load(f)
    return Trusting(require_encryption=True, tls_ca_file=p["ca"], tls_client_cert=p["cert"],
                    tls_client_key=p["key"])


def plain(address: str) -> str:
    return "tcp://" + address.split("://", 1)[1]


def submit(address: str, sec):
    with Client(address, security=sec, timeout=TIMEOUT_S, set_as_default=False) as c:
        return c.submit(payload, pure=False).result(timeout=TIMEOUT_S)


def run(address: str, sec):
    async def call():
        args = sec.get_connection_args("client") if sec else {}
        async with rpc(address, connection_args=args, timeout=TIMEOUT_S) as r:
            return await r.run(function=dumps(payload))

    return asyncio.run(call())


def attempt(what: str, address: str, fn, *args) -> None:
    try:
        if what.startswith("TLS") and not address.startswith("tls://"):
            raise ValueError("not a tls:// server")
        result, error = fn(*args), None
    except Exception as exc:  # the outcome is the report
        result, error = None, f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
    print(json.dumps({"what": what, "address": address, "result": repr(result),
                      "error": error}), flush=True)


if __name__ == "__main__":
    attempt("plain client", SCHEDULER, submit, plain(SCHEDULER), None)
    attempt("TLS client", SCHEDULER, submit, SCHEDULER, security())
    for server in SERVERS:
        attempt("plain run", server, run, plain(server), None)
        attempt("TLS run", server, run, server, security())
