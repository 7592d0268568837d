"""Drawing plans and simulated executions into Drake's Meshcat, and saving them as self-contained HTML."""

from tai_drake.visualization.replay import (
    draw_ghost,
    draw_path,
    draw_spheres,
    html_has_animation,
    object_shapes,
    record_execution,
    tool_path,
    write_html,
)

__all__ = ["draw_ghost", "draw_path", "draw_spheres", "html_has_animation", "object_shapes", "record_execution", "tool_path",
           "write_html"]
