// What the browser keeps between reloads, in sessionStorage only (gone when the tab closes): the
// participant's token per study (with the entry it came from) and the researcher's admin token.

export interface StoredEntry {
  token: string;
  /** Which entry made the token ("prolific:PID:STUDY:SESSION", "code:...", "anonymous"). */
  entryKey: string;
}

function area(): Storage | null {
  try {
    return window.sessionStorage;
  } catch {
    return null; // storage disabled: the session still works, it just cannot survive a reload
  }
}

function read(key: string): string | null {
  try {
    return area()?.getItem(key) ?? null;
  } catch {
    return null;
  }
}

function write(key: string, value: string | null): void {
  try {
    if (value === null) area()?.removeItem(key);
    else area()?.setItem(key, value);
  } catch {
    // quota or privacy mode: nothing to keep
  }
}

const participantKey = (slug: string) => `interject.participant.${slug}`;
const ADMIN_KEY = "interject.admin-token";

export function loadEntry(slug: string): StoredEntry | null {
  const raw = read(participantKey(slug));
  if (raw === null) return null;
  try {
    const value: unknown = JSON.parse(raw);
    if (typeof value === "object" && value !== null && "token" in value && "entryKey" in value) {
      const { token, entryKey } = value;
      if (typeof token === "string" && typeof entryKey === "string") return { token, entryKey };
    }
  } catch {
    // a corrupt value is no entry
  }
  return null;
}

export function saveEntry(slug: string, entry: StoredEntry | null): void {
  write(participantKey(slug), entry === null ? null : JSON.stringify(entry));
}

export function loadAdminToken(): string | null {
  return read(ADMIN_KEY);
}

export function saveAdminToken(token: string | null): void {
  write(ADMIN_KEY, token);
}
