"""Poisson draws on the CPU in independently seeded chunks, spread over the shared thread pool.

``torch.poisson`` draws one value at a time on one thread on the CPU. Here the flattened rates are cut into
chunks of :data:`POISSON_CHUNK` values, each drawn from its own generator seeded by a draw from the caller's
generator. The chunks and their seeds do not depend on the number of threads, so a seed gives the same draws
everywhere.
"""

from __future__ import annotations

import torch

from fcndepth.speed.threads import thread_map

#: Values per independently seeded chunk of draws.
POISSON_CHUNK = 1 << 17


def eligible(rate: torch.Tensor) -> bool:
    """Return whether the chunked draws apply: rates on the CPU, more than one chunk of them."""
    return rate.device.type == "cpu" and rate.numel() > POISSON_CHUNK


def poisson(rate: torch.Tensor, generator: torch.Generator | None) -> torch.Tensor:
    """Return Poisson draws with mean ``rate`` (a detached CPU tensor), chunk by chunk in the thread pool.

    Args:
        rate: the means, on the CPU, not recording a gradient.
        generator: the CPU generator that seeds the chunks (one draw per chunk).
    """
    flat = rate.contiguous().view(-1)
    out = torch.empty_like(flat)
    n_chunks = -(-flat.numel() // POISSON_CHUNK)
    seeds = torch.randint(0, 2**62, (n_chunks,), generator=generator).tolist()

    def draw(i: int) -> None:
        part = slice(i * POISSON_CHUNK, (i + 1) * POISSON_CHUNK)
        out[part] = torch.poisson(flat[part], generator=torch.Generator().manual_seed(seeds[i]))

    thread_map(draw, n_chunks)
    return out.view(rate.shape)
