"""Small outputs (a report page, a figure) written as OUTPUT is: into a temporary renamed into place, or into the
device or FIFO the path names (see scanbatch.io.paths.destination for the checks before)."""

from __future__ import annotations

from scanbatch.io import Destination, atomic_output


def write_file(destination: Destination, data: bytes) -> None:
    if destination.stream:
        with destination.open_stream() as stream:
            stream.write(data)
    else:
        with atomic_output(destination) as temporary:
            temporary.write_bytes(data)
