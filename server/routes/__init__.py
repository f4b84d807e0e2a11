"""The API's routers, one per resource (docs/architecture.md "Server API")."""
from server.routes import commands, instructor, presets, recordings, sessions, stream, system, twin

ROUTERS = [sessions.router, commands.router, stream.router, twin.router, presets.router, system.router,
           instructor.router, recordings.router]
