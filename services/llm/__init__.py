"""The one Ollama client wrapper used by the planner (and later the VLM)."""

from services.llm.client import LLMClient, LLMReply, LLMUnavailable

__all__ = ["LLMClient", "LLMReply", "LLMUnavailable"]
