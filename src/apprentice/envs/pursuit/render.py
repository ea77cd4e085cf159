"""Drawing a pursuit game in the spirit of the pursuit-game thesis's figures (pygame, imported lazily).

Humans are red triangles and computers green ones, pointing where they face, with their index
beside them in yellow; captured players turn yellow; each active player's capture window is a
translucent box of its team's colour; goals are red squares; scores run down the left edge
(computers) and the right edge (humans), and a message line sits below the grid.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from apprentice.envs.pursuit.game import ACTIVE, CAPTURED, DIRS, PursuitGame

CELL = 48
MARGIN = 64
FOOTER = 40
HUMAN, COMPUTER, YELLOW = (220, 40, 40), (40, 170, 60), (240, 210, 30)


def pygame_module() -> Any:
    """pygame, imported on first use (the ``games`` extra), or a clear error."""
    try:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame
    except ImportError as exc:  # pragma: no cover - depends on the install
        from apprentice.errors import UserError

        raise UserError(
            "rendering the pursuit game needs pygame: pip install 'apprentice[games]'"
        ) from exc
    return pygame


def frame_size(game: PursuitGame) -> tuple[int, int]:
    """``(width, height)`` in pixels of a frame."""
    cfg = game.config
    return 2 * MARGIN + cfg.width * CELL, MARGIN + cfg.height * CELL + FOOTER


def draw(
    game: PursuitGame, g: int, scores: np.ndarray, message: str = "", surface: Any = None
) -> Any:
    """Draw game ``g`` onto ``surface`` (a new one when None) and return the surface."""
    pygame = pygame_module()
    if not pygame.font.get_init():
        pygame.font.init()
    cfg = game.config
    size = frame_size(game)
    if surface is None:
        surface = pygame.Surface(size)
    surface.fill((250, 250, 250))
    ox, oy = MARGIN, MARGIN // 2
    font = pygame.font.Font(None, 22)
    for x in range(cfg.width + 1):
        pygame.draw.line(
            surface, (200, 200, 200), (ox + x * CELL, oy), (ox + x * CELL, oy + cfg.height * CELL)
        )
    for y in range(cfg.height + 1):
        pygame.draw.line(
            surface, (200, 200, 200), (ox, oy + y * CELL), (ox + cfg.width * CELL, oy + y * CELL)
        )
    for i, (gx, gy) in enumerate(game.goals[g]):
        rect = pygame.Rect(ox + gx * CELL + 2, oy + gy * CELL + 2, CELL - 4, CELL - 4)
        pygame.draw.rect(surface, HUMAN, rect, width=4)
        surface.blit(font.render(f"G{i + 1}", True, HUMAN), rect.move(4, 4))
    overlay = pygame.Surface(size, pygame.SRCALPHA)
    nh = cfg.n_humans
    for p in range(cfg.n_players):
        if game.status[g, p] != ACTIVE:
            continue
        colour = HUMAN if p < nh else COMPUTER
        depth, across = game.window[p]
        x, y = game.pos[g, p]
        ahead, side = DIRS[game.theta[g, p]], DIRS[(game.theta[g, p] + 1) % 4]
        corners = [
            np.array([x, y]) + ahead * f + side * s
            for f in (0, depth - 1)
            for s in (-(across // 2), across // 2)
        ]
        lo = np.clip(np.min(corners, 0), 0, [cfg.width - 1, cfg.height - 1])
        hi = np.clip(np.max(corners, 0), 0, [cfg.width - 1, cfg.height - 1])
        rect = pygame.Rect(
            ox + lo[0] * CELL,
            oy + lo[1] * CELL,
            (hi[0] - lo[0] + 1) * CELL,
            (hi[1] - lo[1] + 1) * CELL,
        )
        pygame.draw.rect(overlay, (*colour, 40), rect)
        pygame.draw.rect(overlay, (*colour, 140), rect, width=2)
    surface.blit(overlay, (0, 0))
    for p in range(cfg.n_players):
        colour = HUMAN if p < nh else COMPUTER
        if game.status[g, p] == CAPTURED:
            colour = YELLOW
        x, y = game.pos[g, p]
        cx, cy = ox + (x + 0.5) * CELL, oy + (y + 0.5) * CELL
        ahead = DIRS[game.theta[g, p]].astype(float)
        side = np.array([-ahead[1], ahead[0]])
        r = CELL * 0.38
        tip = (cx + ahead[0] * r, cy + ahead[1] * r)
        left = (cx - ahead[0] * r + side[0] * r * 0.8, cy - ahead[1] * r + side[1] * r * 0.8)
        right = (cx - ahead[0] * r - side[0] * r * 0.8, cy - ahead[1] * r - side[1] * r * 0.8)
        pygame.draw.polygon(surface, colour, [tip, left, right])
        pygame.draw.polygon(surface, (60, 60, 60), [tip, left, right], width=1)
        label = font.render(str(p + 1), True, (160, 130, 0))
        surface.blit(label, (cx + r * 0.6, cy - r * 1.1))
    for p in range(cfg.n_players):
        text = font.render(f"{p + 1}: {scores[p]:+.2f}", True, HUMAN if p < nh else COMPUTER)
        if p < nh:
            surface.blit(text, (ox + cfg.width * CELL + 6, oy + 4 + 20 * p))
        else:
            surface.blit(text, (4, oy + 4 + 20 * (p - nh)))
    footer = message or f"step {int(game.t[g])} / {cfg.max_steps}"
    surface.blit(font.render(footer, True, (30, 30, 30)), (ox, oy + cfg.height * CELL + 10))
    return surface


def to_array(surface: Any) -> np.ndarray:
    """A surface as an ``(H, W, 3)`` uint8 array."""
    pygame = pygame_module()
    return np.ascontiguousarray(np.transpose(pygame.surfarray.pixels3d(surface), (1, 0, 2)))
