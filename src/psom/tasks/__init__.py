"""Data generators for the book's benchmark tasks, one module per task.

Task modules are imported explicitly, e.g. ``from psom.tasks import puma``; this
package imports nothing itself, so adding a task never slows down ``import psom``.
"""
