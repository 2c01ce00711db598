// The answers of the unit on screen, kept in localStorage on every change: a reload (or a
// crashed browser) comes back to the same unit, page and answers.

const key = (token, unit) => `lipsync-study:${token.slice(0, 16)}:${unit}`;

export function loadDraft(token, unit) {
  try {
    return JSON.parse(localStorage.getItem(key(token, unit))) || null;
  } catch {
    return null;
  }
}

export function saveDraft(token, unit, draft) {
  try {
    localStorage.setItem(key(token, unit), JSON.stringify(draft));
  } catch {
    // A full or disabled storage only costs resuming after a reload.
  }
}

export function clearDraft(token, unit) {
  try {
    localStorage.removeItem(key(token, unit));
  } catch {
    // as above
  }
}
