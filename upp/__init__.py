"""upp: visual-prompt-guided unified pushing policy."""
