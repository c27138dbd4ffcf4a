"""The LLM backends behind one interface (:class:`ChatLLM`): Ollama, an OpenAI-compatible chat
endpoint, and an embedded local model; :func:`services.llm.select.make_llm` picks one."""

from services.llm.base import ChatLLM, LLMReply, LLMUnavailable
from services.llm.ollama_client import OllamaClient

__all__ = ["ChatLLM", "LLMReply", "LLMUnavailable", "OllamaClient"]
